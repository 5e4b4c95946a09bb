# .gitlab-ci.yml in your repository (or include it): your scenarios (./scenarios/*.toml, each with
# its [expected] metrics from `hdtc regen`) against the hdtc-fmu FMUs.
hdtc-regress:
  image: python:3.11-bookworm       # glibc >= 2.32 for the FMU binaries (docs/interop.md)
  variables:
    HDTC_REPOSITORY: https://gitlab.com/your-group/hdtc-fmu.git
  script:
    - git clone --depth 1 "$HDTC_REPOSITORY" .hdtc
    - make -C .hdtc fmus
    - export PATH="$PWD/.hdtc/.venv/bin:$PATH"
    - bash .hdtc/examples/ci/regress.sh results
  artifacts:
    when: always
    paths:
      - results/
    reports:
      junit: results/junit.xml
