import time
from .lab import *
from .test_player_browser import write_player_notebook
import nbformat
def test_debug(jupyter_server, lab_page):
    path = write_player_notebook(jupyter_server.root / "dbg.ipynb")
    nb = nbformat.read(path, 4)
    nb.cells.append(nbformat.v4.new_code_cell(
        "import time\nt=time.perf_counter()\nfor i in range(60): player.set_frame(i)\n"
        "print('kernel ms/frame', (time.perf_counter()-t)/60*1e3)\n"
        "three = [play(FakeMotion(walking_figure(60, 30.0))) for _ in range(1)]\n"
        "from IPython.display import display\n"))
    nbformat.write(nb, path)
    t0 = time.monotonic()
    open_notebook(lab_page, jupyter_server, "dbg.ipynb")
    t1 = time.monotonic()
    run_all(lab_page)
    t2 = time.monotonic()
    wait_for_canvas(lab_page)
    t3 = time.monotonic()
    print("open %.1f run %.1f canvas %.1f" % (t1-t0, t2-t1, t3-t2))
    print(lab_page.locator(".jp-OutputArea-output").last.inner_text())
    before = screenshot_canvas(lab_page)
    t = time.monotonic()
    move_slider(lab_page, 30)
    for _ in range(100):
        if changed_pixels(before, screenshot_canvas(lab_page)) > 1000: break
    print("slider->redraw %.2f s" % (time.monotonic()-t))
    screenshot_canvas(lab_page).save("/tmp/dbg_light.png")
    print(lab_page.console_errors)
