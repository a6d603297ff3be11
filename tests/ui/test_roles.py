"""What each role sees: navigation, redirects away from forbidden pages, admin-only actions."""

from __future__ import annotations

import httpx
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _nav(page) -> list[str]:
    return page.locator("#nav a").all_inner_texts()


def test_client_does_not_see_the_labelling_page(open_as, ui_server):
    page = open_as("client1")  # through a one-time login link /#login=CODE
    page.wait_for_selector("main[data-page='transfer']")
    assert "login=" not in page.url  # the code is removed from the address bar
    assert _nav(page) == ["Models", "Transfer"]
    page.goto(f"{ui_server.url}/#/label")
    page.wait_for_selector("#app-error:not([hidden])")
    assert "not available to the client role" in page.inner_text("#app-error")
    assert page.get_attribute("main", "data-page") == "transfer"
    assert page.locator("#label-submit").count() == 0
    page.goto(f"{ui_server.url}/#/models")
    page.wait_for_selector("main[data-page='models']")
    page.wait_for_selector(".models-page h2")
    assert page.locator(".admin-action").count() == 0  # read only: no train, no activate


def test_expert_sees_no_admin_pages_or_actions(open_as, ui_server):
    page = open_as("expert1")
    page.wait_for_selector("main[data-page='label']")
    assert _nav(page) == ["Label"]
    for route in ["corpus", "compare", "models", "jobs", "transfer"]:
        page.goto(f"{ui_server.url}/#/{route}")
        page.wait_for_function(
            "r => location.hash === '#/label' && document.querySelector('main').dataset.page"
            " === 'label'", arg=route,
        )
        assert "not available to the expert role" in page.inner_text("#app-error")
    assert page.locator(".admin-action").count() == 0
    assert page.locator("text=Set anchor").count() == 0


def test_admin_sees_every_page_and_the_admin_actions(open_as):
    page = open_as("admin1", "models")
    assert _nav(page) == ["Label", "Compare", "Corpus", "Models", "Transfer", "Jobs"]
    page.wait_for_selector("text=Train now")
    assert page.locator(".admin-action").count() >= 2  # train now, run evaluation


def test_bad_code_one_time_code_and_logout(browser, ui_server):
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        page = ctx.new_page()
        console_errors: list[str] = []
        page.on("console", lambda m: m.type == "error" and console_errors.append(m.text))
        page.goto(f"{ui_server.url}/")
        page.wait_for_selector("main[data-page='login']")
        assert not page.is_visible("#logout")  # `hidden` is not overridden by button styles
        assert console_errors == []  # a logged-out visit is no error (was a 401 from /auth/me)
        page.fill("#login-code", "not-a-code")
        page.click("button[type='submit']")
        page.wait_for_selector(".error:not([hidden])")
        assert "not valid" in page.inner_text("form .error")
        page.fill("#login-code", ui_server.accounts["expert1"].token)  # an API token is no code
        page.click("button[type='submit']")
        page.wait_for_selector("form .error:has-text('login code is not valid')")
        code = ui_server.login_code("expert1")
        page.fill("#login-code", f"{ui_server.url}/#login={code}")  # a pasted link works too
        page.click("button[type='submit']")
        page.wait_for_selector("main[data-page='label']")
        cookie = next(c for c in ctx.cookies() if c["name"] == "motionstyle_session")
        assert cookie["value"] != ui_server.accounts["expert1"].token
        page.click("#logout")
        page.wait_for_selector("main[data-page='login']")
        page.goto(f"{ui_server.url}/#/label")
        page.wait_for_selector("main[data-page='login']")  # the cookie is gone
        # the session ended on the server: the old cookie value no longer passes
        r = httpx.get(f"{ui_server.url}/api/v1/auth/me",
                      cookies={"motionstyle_session": cookie["value"]})
        assert r.status_code == 401
        page.goto(f"{ui_server.url}/#login={code}")  # the used code does not work again
        page.wait_for_selector("main[data-page='login'] .error:not([hidden])")
        assert "already used" in page.inner_text("main .error")
    finally:
        ctx.close()


def test_an_ended_session_returns_to_the_login_page(open_as, ui_server):
    page = open_as("client1", "transfer")
    page.context.clear_cookies()  # as when the cookie expires or the token is revoked
    page.goto(f"{ui_server.url}/#/models")
    page.wait_for_selector("main[data-page='login']")
    assert "Your session has ended" in page.inner_text("main .error")
    page.goto(f"{ui_server.url}/#login=not-a-valid-code")
    # the previous error is still shown until the link has been tried: wait for the new one
    page.wait_for_selector("main[data-page='login'] .error:has-text('login link did not work')")
    assert page.inner_text("main .error").startswith("The login link did not work:")
