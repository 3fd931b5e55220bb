import inspect, nbformat
from . import synthetic
from .lab import *
def test_debug(jupyter_server, lab_page):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(inspect.getsource(synthetic)),
        nbformat.v4.new_code_cell(
            "from workbench.viz import play\n"
            "import numpy as np\n"
            "a = FakeMotion(walking_figure(60, 30.0), source='/x/walk_30fps.bvh')\n"
            "p = walking_figure(480, 120.0, stride_hz=0.5)*100\n"
            "pz = np.stack([p[...,0], -p[...,2], p[...,1]], -1)\n"
            "player = play(a, positions=pz, parents=WALKER_PARENTS, fps=120, up='y', unit_scale=0.01)\n"
            "player")]
    nbformat.write(nb, jupyter_server.root / "dbg.ipynb")
    open_notebook(lab_page, jupyter_server, "dbg.ipynb")
    run_all(lab_page)
    wait_for_canvas(lab_page)
    lab_page.wait_for_timeout(500)
    screenshot_canvas(lab_page).save("/tmp/dbg_a.png")
    box = canvas(lab_page).bounding_box()
    lab_page.mouse.move(box["x"] + 300, box["y"] + 200)
    lab_page.mouse.down()
    lab_page.mouse.move(box["x"] + 340, box["y"] + 200, steps=5)
    lab_page.mouse.up()
    lab_page.wait_for_timeout(500)
    screenshot_canvas(lab_page).save("/tmp/dbg_b.png")
    move_slider(lab_page, 200)
    lab_page.wait_for_timeout(1000)
    screenshot_canvas(lab_page).save("/tmp/dbg_c.png")
    lab_page.screenshot(path="/tmp/dbg_page.png")
