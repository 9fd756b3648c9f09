"""The tutorials in ``examples/*.ipynb`` run, cell by cell, as a user would run them (Jupyter's own
client and kernel), and are stored without outputs."""

from pathlib import Path

import nbformat
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))


def test_there_are_the_five_tutorials():
    assert [p.stem for p in NOTEBOOKS] == ["01_design_by_hand", "02_plants", "03_your_controller",
                                          "04_robustness_sweep", "05_gymnasium"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_a_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: strip its outputs"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_a_notebook_runs_from_top_to_bottom(path, tmp_path):
    from nbclient import NotebookClient
    nb = nbformat.read(path, as_version=4)
    # a cell that raises fails the test with its traceback; each cell gets 3 minutes (a cold compile);
    # the kernel draws figures inline, as in Jupyter
    NotebookClient(nb, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any(o.output_type == "stream" for o in outputs)
    if "plt." in "".join(c.source for c in nb.cells):     # a notebook that plots shows its figures
        assert any(o.output_type == "display_data" and "image/png" in o.data for o in outputs)
