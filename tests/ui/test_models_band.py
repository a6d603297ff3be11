"""The models page draws Figure 1 with the model's uncertainty band (kernel ridge), and says
so when a model has no predictive variance."""

from __future__ import annotations

import pytest

from tests.ui.helpers import save_artifact

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# Vertical extent (px) of each band polygon at every alpha: its points are the upper edge left
# to right, then the lower edge right to left.
BAND_WIDTHS = """ps => ps.map(p => {
  const xy = p.getAttribute('points').trim().split(' ').map(s => s.split(',').map(Number));
  const n = xy.length / 2;
  return xy.slice(0, n).map((u, k) => xy[2 * n - 1 - k][1] - u[1]);
})"""


def _model_of_kind(ui_server, kind: str) -> int:
    with ui_server.api("admin") as admin:
        found = [m["id"] for m in admin.get("/models", params={"kind": kind}).json()["items"]]
        if not found:
            ui_server.wait_job(admin.post("/models/train", json={"kind": kind}).json())
            found = [m["id"] for m in admin.get("/models", params={"kind": kind}).json()["items"]]
    assert found, f"no {kind} model could be trained"
    return found[0]


def _draw(page, model_id: int, band: str) -> None:
    page.select_option("#curve-model", str(model_id))
    page.click("text=Draw curves")
    page.wait_for_selector(f".curve-note[data-band='{band}']")


def test_figure_1_band_drawn_for_kernel_ridge_and_explained(open_as, ui_server, trained_model):
    krr = _model_of_kind(ui_server, "krr")
    ridge = _model_of_kind(ui_server, "ridge")
    page = open_as("client1", "models")
    page.wait_for_selector(f"#curve-model option[value='{krr}']", state="attached")
    help_line = page.inner_text(".band-help")
    assert "where the model is unsure" in help_line and "kernel ridge" in help_line

    _draw(page, krr, "drawn")
    bands = page.locator(".chart polygon.band")
    assert sorted(bands.evaluate_all("ps => ps.map(p => p.dataset.series)")) == [
        "Flow", "Time", "Weight"]
    widths = bands.evaluate_all(BAND_WIDTHS)
    for w in widths:
        assert len(w) == 31 and min(w) >= 0 and max(w) > 1  # a visible band, upper above lower
    assert page.locator(".chart polyline.curve").count() == 3
    assert "± 2 standard deviations" in page.inner_text(".curve-note")
    page.locator(".curve-note").scroll_into_view_if_needed()
    save_artifact(page, "models-figure-1-band")

    _draw(page, ridge, "none")
    assert page.locator(".chart polygon.band").count() == 0
    assert page.locator(".chart polyline.curve").count() == 3
    assert "ridge model gives no predictive variance" in page.inner_text(".curve-note")
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests
