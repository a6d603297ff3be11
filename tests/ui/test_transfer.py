"""A client restyles a take from the transfer page and downloads the result."""

from __future__ import annotations

import pytest

from tests.ui.helpers import save_artifact

pytestmark = [pytest.mark.browser, pytest.mark.slow]

def test_a_transfer_run_from_the_page_completes_and_offers_the_bvh(
    open_as, ui_server, trained_model
):
    take_id = ui_server.take_ids[0]
    page = open_as("client1", "transfer")
    page.wait_for_selector(f"#transfer-take option[value='{take_id}']", state="attached")
    page.select_option("#transfer-take", str(take_id))
    page.wait_for_function("() => Number(document.querySelector('.viewer').dataset.draws) > 0")
    page.focus("#transfer-flow")
    page.keyboard.press("ArrowRight")  # +0.5 (the default step)
    page.keyboard.press("ArrowRight")
    page.focus("#transfer-weight")
    page.keyboard.press("Shift+ArrowLeft")  # -0.1
    page.focus("#transfer-time")
    page.keyboard.press("End")  # the Sudden pole
    page.click("#transfer-run")
    page.wait_for_selector(".job-progress")
    page.wait_for_selector("#transfer-download", timeout=180_000)
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests

    with ui_server.api("client") as api:
        transfers = api.get("/transfers").json()["items"]
        mine = max(transfers, key=lambda t: t["id"])
    assert mine["status"] == "succeeded" and mine["take_id"] == take_id
    assert mine["target"] == {"flow": 1.0, "weight": -0.1, "time": 3.0}
    assert page.get_attribute(".transfer-page", "data-transfer") == str(mine["id"])
    # one id for the user: the transfer's own, in the progress line, the title, the address and
    # the history; the job that computed it stays background detail
    tid = mine["id"]
    progress = page.inner_text(".job-progress .job-text")
    assert progress.startswith(f"Transfer #{tid}: succeeded"), progress
    assert "job" not in progress.lower(), progress
    assert page.get_attribute(".job-progress", "title") == f"background job {mine['job_id']}"
    assert page.inner_text("#transfer-title") == f"Transfer #{tid}: succeeded"
    assert page.evaluate("() => location.hash") == f"#/transfer/{tid}"
    assert page.title().startswith(f"Transfer #{tid} ")
    assert page.get_attribute("#transfer-link", "href") == f"#/transfer/{tid}"
    page.wait_for_selector(f"tr[data-transfer='{tid}'] a:text-is('Transfer #{tid}')")

    # input and result play side by side in sync; the snippets are drawn on the timeline
    views = page.locator(".transfer-page .viewer")
    assert views.count() == 2
    page.wait_for_function(
        "() => [...document.querySelectorAll('.transfer-page .viewer')]"
        ".every(v => Number(v.dataset.draws) > 0)"
    )
    n_snippets = len(mine["report"]["snippets"])
    assert n_snippets >= 1
    assert page.locator(".track .segment").count() == n_snippets
    assert page.locator("table.snippets tbody tr").count() == n_snippets
    page.click(".player .play")  # pause, then compare the phases of the two views
    frames = page.eval_on_selector_all(
        ".transfer-page .viewer", "vs => vs.map(v => Number(v.dataset.frame))"
    )
    with ui_server.api("client") as api:
        n_in = api.get(f"/takes/{take_id}").json()["n_frames"]
        n_out = api.get(f"/takes/{mine['result_take_id']}").json()["n_frames"]
    phases = [frames[0] / (n_in - 1), frames[1] / (n_out - 1)]
    assert abs(phases[0] - phases[1]) < 0.02, (frames, n_in, n_out)
    save_artifact(page, "transfer-1280x800")

    with page.expect_download() as info:
        page.click("#transfer-download")
    download = info.value
    assert download.suggested_filename == f"transfer-{tid}.bvh"
    text = open(download.path(), encoding="utf-8").read()
    assert text.startswith("HIERARCHY") and "MOTION" in text
    with ui_server.api("client") as api:
        assert api.get(f"/transfers/{mine['id']}/bvh").text == text

    # the address names the transfer: opened again, in a fresh page, it shows that transfer
    again = open_as("client1", "transfer")
    again.goto(f"{ui_server.url}/#/transfer/{tid}")
    again.wait_for_selector(f"#transfer-title:text-is('Transfer #{tid}: succeeded')")
    assert again.get_attribute("#transfer-download", "download") == f"transfer-{tid}.bvh"
    assert again.get_attribute(".transfer-page", "data-transfer") == str(tid)
    assert again.evaluate("() => location.hash") == f"#/transfer/{tid}"
    # choosing another input leaves the transfer: the address is the plain page again
    again.select_option("#transfer-take", str(ui_server.take_ids[1]))
    again.wait_for_function("() => location.hash === '#/transfer'")
    assert not again.console_errors, again.console_errors

    # the admin's job list says which transfer a transfer job computed
    jobs = open_as("admin1", "jobs")
    jobs.wait_for_selector(f".job-subject:has-text('transfer #{tid}')")


def test_a_keyframed_transfer_sends_the_keyframes_set_on_the_timeline(
    open_as, ui_server, trained_model
):
    take_id = ui_server.take_ids[1]
    page = open_as("admin1", "transfer")
    page.wait_for_selector(f"#transfer-take option[value='{take_id}']", state="attached")
    page.select_option("#transfer-take", str(take_id))
    page.wait_for_function("() => Number(document.querySelector('.viewer').dataset.frame) >= 0")
    page.click(".player .play")  # pause
    page.check("#mode-keys")
    seek = "(el, f) => { el.value = String(f); el.dispatchEvent(new Event('input')); }"
    for frame, key in [(0, "ArrowRight"), (120, "ArrowLeft")]:
        page.eval_on_selector(".transfer-page .scrub", seek, frame)
        page.focus("#transfer-flow")
        page.keyboard.press("Home" if key == "ArrowLeft" else "End")
        page.click("#transfer-add-key")
    assert page.locator(".track .marker").count() == 2
    assert page.locator(".keyframes li").count() == 2
    page.click("#transfer-run")
    page.wait_for_selector("#transfer-download", timeout=180_000)
    transfer_id = int(page.get_attribute(".transfer-page", "data-transfer"))
    with ui_server.api("admin") as api:
        transfer = api.get(f"/transfers/{transfer_id}").json()
    assert transfer["status"] == "succeeded" and transfer["target"] is None
    assert [(k["time_s"], k["flow"], k["weight"], k["time"]) for k in transfer["keyframes"]] == [
        (0.0, 3.0, 0.0, 0.0), (4.0, -3.0, 0.0, 0.0)]
    assert not page.console_errors, page.console_errors


def test_a_client_uploads_an_input_on_the_transfer_page(open_as, ui_server):
    from app.demo.corpus import demo_corpus

    extra = demo_corpus(n_performers=5)[4]
    page = open_as("client1", "transfer")
    page.set_input_files("#transfer-file", files=[{
        "name": "my-recording.bvh", "mimeType": "text/plain", "buffer": extra.bvh_text.encode(),
    }])
    page.wait_for_function(
        "() => document.querySelector('#transfer-take').selectedOptions[0]"
        ".textContent.includes('my-recording')"
    )
    page.wait_for_function("() => Number(document.querySelector('.viewer').dataset.frame) >= 0")
    assert page.inner_text(".frame-readout").endswith(f"/ {extra.motion.n_frames}")
    with ui_server.api("client") as api:
        takes = api.get("/takes", params={"q": "my-recording"}).json()["items"]
    assert [t["name"] for t in takes] == ["my-recording"]
    assert not page.console_errors and not page.failed_requests
