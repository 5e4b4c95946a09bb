"""examples/paper.ipynb runs from top to bottom (nbclient, a real kernel) and shows what it says."""
import json
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from support import ROOT

NOTEBOOK = ROOT / "examples" / "paper.ipynb"


def test_the_example_notebook_runs_and_shows_its_results(fmus, tmp_path):
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(notebook, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3, "the D(v), Figs. 8-9 and sweep plots were drawn"
    text = "\n".join(o.get("text", "") if o.output_type == "stream" else json.dumps(o.get("data", {}))
                     for o in outputs)
    assert "'dynamic_factor_max': 0.2915" in text and "'time_0_100_kmh': 43.778" in text, "the single run's figures"
    assert "largest deviation of the co-simulation from the reference" in text
    worst = float(text.split("from the reference: ")[1].split()[0])
    assert worst < 1e-3
    assert "25 points, 0 failed" in text
    assert (ROOT / "out" / "notebook_sweep" / "reducer_and_diameter.parquet").is_file()
