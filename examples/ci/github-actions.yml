# .github/workflows/hdtc-regress.yml in your repository: your scenarios (./scenarios/*.toml, each
# with its [expected] metrics from `hdtc regen`) against the hdtc-fmu FMUs, on every push.
name: hdtc scenario regression
on: [push, pull_request]

jobs:
  regress:
    runs-on: ubuntu-24.04          # glibc >= 2.32 for the FMU binaries (docs/interop.md)
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: hdtc-fmu (virtual environment and FMUs)
        run: |
          git clone --depth 1 "${HDTC_REPOSITORY:-https://github.com/your-org/hdtc-fmu.git}" .hdtc
          make -C .hdtc fmus
      - name: scenario regression
        run: |
          export PATH="$PWD/.hdtc/.venv/bin:$PATH"
          bash .hdtc/examples/ci/regress.sh results
      - name: results (reports, plots, series)
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: hdtc-results
          path: results/
      - name: test report
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: results/junit.xml
