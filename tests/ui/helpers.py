"""Helpers shared by the browser tests."""

from __future__ import annotations

from pathlib import Path

from tests.conftest import REPO_ROOT

ARTIFACTS = REPO_ROOT / "tests" / "artifacts"


def save_artifact(page, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path


def item_key(data_item: str) -> str:
    """``"fragment:3"`` (the page's data-item) -> ``"f:3"`` (the database's item_key)."""
    kind, _, number = data_item.partition(":")
    return {"fragment": "f", "blend": "b"}[kind] + ":" + number


def expert_labels(db_url: str, annotator_id: int) -> dict[str, tuple[float, float, float]]:
    """The annotator's first (non-repeat) expert labels by item key."""
    import sqlalchemy as sa

    engine = sa.create_engine(db_url)
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                sa.text(
                    "SELECT item_key, flow, weight, time FROM labels WHERE annotator_id = :a "
                    "AND source = 'expert' AND is_repeat = :no"
                ),
                {"a": annotator_id, "no": False},
            ).all()
    finally:
        engine.dispose()
    return {key: (flow, weight, time) for key, flow, weight, time in rows}


def current_item(page) -> str:
    return page.eval_on_selector(".label-page", "el => el.dataset.item || ''")


def wait_for_new_item(page, previous: str, timeout_ms: int = 15_000) -> str:
    """Wait until the labelling page shows an item other than ``previous``, drawn."""
    page.wait_for_function(
        """prev => {
            const el = document.querySelector('.label-page');
            const v = document.querySelector('.label-page .viewer');
            return el && el.dataset.item && el.dataset.item !== prev && v
                && Number(v.dataset.draws) > 0;
        }""",
        arg=previous,
        timeout=timeout_ms,
    )
    return current_item(page)


def slider_values(page) -> tuple[float, float, float]:
    return tuple(
        float(page.input_value(f"#label-{factor}")) for factor in ("flow", "weight", "time")
    )
