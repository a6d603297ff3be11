"""All configuration, read once from the environment (prefix ``MOTIONSTYLE_``).

Nothing else in the code base reads ``os.environ``; the API receives a ``Settings`` through a
dependency and the worker builds one in ``main()`` and passes values down.
"""

from __future__ import annotations

import secrets
from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_VAR_DIR = Path.cwd() / "var"
SECRET_KEY_FILE = "secret_key"  # under var_dir: the generated development secret
MIN_SECRET_KEY_CHARS = 32
DEFAULT_PREVIEW_MAX_SECONDS = 60.0  # longest take the live preview restyles
PLACEHOLDER_SECRETS = frozenset(
    {"", "changeme", "change-me", "change_me", "changethis", "secret", "placeholder",
     "development", "dev", "test", "motionstyle", "please-change-me", "xxx"}
)


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="MOTIONSTYLE_", extra="ignore")

    environment: str = Field("development", description="development | production | test")
    database_url: str = Field(
        "", description="SQLAlchemy URL; empty means SQLite at var/motionstyle.db"
    )
    var_dir: Path = Field(DEFAULT_VAR_DIR, description="where the embedded database lives")
    host: str = "127.0.0.1"
    port: int = 8000
    api_processes: int = Field(
        1, ge=1, description="web server processes of `motionstyle serve` (PostgreSQL only: "
        "the embedded SQLite database is served from one process)"
    )
    frontend_dir: Path = REPO_ROOT / "frontend"

    # Upload limits
    max_upload_bytes: int = Field(20 * 1024 * 1024, gt=0)
    max_frames: int = Field(100_000, gt=0)
    max_joints: int = Field(500, gt=0, description="joints of an uploaded take")
    max_frame_joints: int = Field(
        2_000_000, gt=0, description="frames x joints of an uploaded take (parse memory)"
    )
    min_fps: float = Field(1.0, gt=0, description="lowest frame rate of an uploaded take")
    max_fps: float = Field(1000.0, gt=0, description="highest frame rate of an uploaded take")
    library_root: Path | None = Field(
        None, description="the directory under which an admin may import a library of BVH "
        "files (POST /library/imports); unset: no import through the API"
    )

    # Live style preview (POST /transfers/preview)
    preview_max_seconds: float = Field(
        DEFAULT_PREVIEW_MAX_SECONDS,
        gt=0,
        allow_inf_nan=False,
        description="longest take (seconds) the live preview restyles; longer ones answer 422 "
        "and go through the queued transfer",
    )

    # Authentication
    secret_key: SecretStr = Field(
        SecretStr(""),
        description="server secret keying the hashes of API tokens, login codes and sessions; "
        "required in production, generated in development (kept in var_dir) and in tests",
    )
    login_code_ttl_s: float = Field(600.0, gt=0, description="life of a one-time login code")
    session_ttl_s: float = Field(
        14 * 24 * 3600.0, gt=0, description="life of a browser session after its login"
    )

    # Worker
    in_process_worker: bool = True
    worker_poll_interval_s: float = Field(0.5, gt=0)
    lease_s: float = Field(30.0, gt=0)
    heartbeat_interval_s: float = Field(5.0, gt=0)
    max_attempts: int = Field(3, ge=1)
    retry_backoff_s: float = Field(2.0, ge=0)
    worker_wakeup: bool = Field(
        True,
        description="wake idle workers when a job is queued (PostgreSQL LISTEN/NOTIFY; the "
        "in-process worker also on SQLite); polling every worker_poll_interval_s stays the "
        "fallback",
    )
    job_retention_s: float = Field(
        7 * 24 * 3600.0, ge=0,
        description="finished jobs older than this are deleted by the scheduler (0 keeps them)",
    )
    job_prune_batch_size: int = Field(1000, ge=1, description="jobs deleted per transaction")

    # Retraining
    retrain_interval_s: float = Field(600.0, ge=0, description="0 disables scheduled retraining")
    retrain_cron: str = Field(
        "", description="five-field cron expression (UTC); when set it replaces the interval"
    )
    worker_concurrency: int = Field(1, ge=1, description="worker processes of `motionstyle worker`")
    worker_shutdown_grace_s: float = Field(
        30.0, ge=0, description="on SIGTERM, wait this long for the current job, then release it"
    )
    retrain_every_n_labels: int = Field(0, ge=0, description="0 disables")
    retrain_model_kind: str = "krr"
    activate_only_if_not_worse: bool = True

    # Content matching
    matching_graph_above: int = Field(
        2000, ge=2,
        description="above this many fragments on one skeleton, content matching stores each "
        "fragment's exact K nearest neighbours instead of all pairs, and clusters and blend "
        "pairs come from that neighbour graph",
    )

    # Demo corpus on first start of an empty database
    seed_demo: bool = True

    @field_validator("database_url")
    @classmethod
    def _normalise_url(cls, value: str) -> str:
        value = value.strip()
        if value.startswith("postgres://"):
            value = "postgresql+psycopg://" + value[len("postgres://") :]
        elif value.startswith("postgresql://"):
            value = "postgresql+psycopg://" + value[len("postgresql://") :]
        return value

    @model_validator(mode="after")
    def _check_fps_range(self) -> Settings:
        if self.min_fps > self.max_fps:
            raise ValueError(f"min_fps ({self.min_fps}) is above max_fps ({self.max_fps})")
        return self

    @model_validator(mode="after")
    def _check_secret_key(self) -> Settings:
        value = self.secret_key.get_secret_value().strip()
        if value.lower() not in PLACEHOLDER_SECRETS and len(value) >= MIN_SECRET_KEY_CHARS:
            return self
        if self.environment == "production":
            raise ValueError(
                "MOTIONSTYLE_SECRET_KEY must be set to a random value of at least "
                f"{MIN_SECRET_KEY_CHARS} characters in production (it is empty, a placeholder "
                "or too short); e.g. `python -c 'import secrets; print(secrets.token_urlsafe(48))'`"
            )
        if value:  # an explicit short or placeholder value outside production: keep it
            return self
        if self.environment == "development":
            generated = _development_secret(self.var_dir)
        else:  # tests: a fresh secret per settings object
            generated = secrets.token_urlsafe(48)
        self.secret_key = SecretStr(generated)
        return self

    @property
    def secret(self) -> str:
        """The server secret as text (for the keyed hashes of :mod:`app.services.auth`)."""
        return self.secret_key.get_secret_value()

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.var_dir / 'motionstyle.db').resolve()}"

    @property
    def is_sqlite(self) -> bool:
        return self.resolved_database_url.startswith("sqlite")


def _development_secret(var_dir: Path) -> str:
    """The development secret kept in ``var_dir`` (created on first use), so tokens issued by
    one process (``motionstyle users create``) are valid in another (``motionstyle serve``)."""
    path = var_dir / SECRET_KEY_FILE
    if path.is_file():
        existing = path.read_text(encoding="ascii").strip()
        if len(existing) >= MIN_SECRET_KEY_CHARS:
            return existing
    var_dir.mkdir(parents=True, exist_ok=True)
    value = secrets.token_urlsafe(48)
    path.write_text(value + "\n", encoding="ascii")
    path.chmod(0o600)
    return value


@lru_cache
def get_settings() -> Settings:
    return Settings()
