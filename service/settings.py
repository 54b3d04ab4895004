"""Service settings: one ``BaseSettings`` read from the environment (prefix ``GRASP_``).

Read them through :func:`get_settings` (cached); tests and embedders pass a ``Settings`` to
``service.api.app.create_app`` instead. List values are JSON (``GRASP_BUILD_COMMAND``), except
``GRASP_BUILD_HANDS``: hand names separated by commas (a JSON list works too).
"""

from __future__ import annotations

import json
import sys
from functools import lru_cache
from typing import Annotated, Literal, get_args

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from service.core.hand.roles import DEFAULT_GRASP_TYPE, DEFAULT_ORDER, GraspTypeName


def _default_build_command() -> list[str]:
    return [sys.executable, "-m", "offline", "build"]


def _every_type() -> list[GraspTypeName]:
    return sorted(get_args(GraspTypeName), key=DEFAULT_ORDER.index)


class Settings(BaseSettings):
    """Everything the server reads from its environment; defaults serve a local SQLite store."""

    model_config = SettingsConfigDict(env_prefix="GRASP_", extra="ignore", frozen=True)

    database_url: str = "sqlite:///./grasp.db"
    # None (or empty): the admin endpoints are disabled and answer 403 "admin_disabled".
    admin_token: SecretStr | None = None
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    workers: int = Field(default=1, ge=1)
    # uvicorn's event loop and HTTP parser: auto takes uvloop and httptools (installed with the
    # service), asyncio and h11 are the pure-Python fallback.
    loop: Literal["auto", "asyncio", "uvloop"] = "auto"
    http: Literal["auto", "h11", "httptools"] = "auto"
    log_level: Literal["critical", "error", "warning", "info", "debug"] = "info"
    # json: one JSON object per line (for log collectors); plain: one readable line per record.
    log_format: Literal["json", "plain"] = "json"
    # One log line per request: off by default, it costs a noticeable share of a table query's
    # time.
    access_log: bool = False
    # FastAPI's own OpenTelemetry instrumentation (spans, metrics, logs), for a process that
    # configures an OpenTelemetry SDK. Off: /metrics (Prometheus) only, and a request skips
    # FastAPI's per-request check for a configured provider (a small share of POST /grasp).
    opentelemetry: bool = False

    # The hand of requests that name none (any stored hand: shipped or imported).
    default_hand: str = "allegro_right"
    # A hand of the build order (the default hand, then build_hands) with no active table set
    # imports its shipped set (service/tablesets/) at start, when this code would build it so.
    shipped_tables: bool = True
    # First start with no active table set for the default hand: start its build.
    build_on_start: bool = True
    # With build_on_start, after the default hand: build each of these hands that has no active
    # table set, one build at a time, once per server start (e.g. "allegro_left,leap_right").
    build_hands: Annotated[list[str], NoDecode] = Field(default_factory=list)
    # The grasp types each of those builds (and the default hand's after its planar set, the
    # one readiness needs), e.g. "planar,pinch"; default: every type.
    build_types: Annotated[list[GraspTypeName], NoDecode] = Field(default_factory=_every_type)
    build_resolution: float = Field(default=0.001, gt=0)  # m, grid step of the default build
    build_workers: int | None = Field(default=None, ge=1)  # None: the builder uses every CPU
    # The builder's command line before its arguments (--hand, --job-id, ...).
    build_command: list[str] = Field(default_factory=_default_build_command, min_length=1)
    # After SIGTERM a cancelled build has this long to mark itself cancelled and exit.
    cancel_grace_seconds: float = Field(default=10.0, gt=0)
    # A queued or running job without a heartbeat for this long is failed (its process died).
    job_stale_seconds: float = Field(default=60.0, gt=0)
    # At start the server waits this long for its kernels before it accepts requests: loading
    # them from the cache takes far less, so a worker never answers 503 warming_up then;
    # compiling them (a CPU the cache was not built for: longer) goes on after, in the
    # background. Measured times to ready: docs/performance.md.
    kernel_wait_seconds: float = Field(default=10.0, ge=0)
    # While the default hand has no table set and its build failed, it is started again after
    # BUILD_RETRY_SECONDS, doubling per consecutive failure up to BUILD_RETRY_MAX_SECONDS, at
    # most BUILD_RETRY_LIMIT times (0: never); about 20 minutes of retries by default.
    build_retry_seconds: float = Field(default=10.0, gt=0)
    build_retry_max_seconds: float = Field(default=300.0, gt=0)
    build_retry_limit: int = Field(default=8, ge=0)

    batch_limit: int = Field(default=10_000, ge=1)  # items per POST /grasp/batch
    # Request bodies above this many bytes are refused (413 body_too_large) before they are
    # read. The largest body is a full batch: the longest realistic POST /grasp item (every
    # field: a 64-character hand, "optimal", object_pose and execution, each of its 12
    # numbers written with 17 significant digits and an exponent) is about 510 bytes as
    # compact JSON and 610 pretty-printed, so BATCH_LIMIT = 10,000 of them is 5.2 to 7.1 MB;
    # 16 MiB leaves more than twice that. Raise it with BATCH_LIMIT.
    max_body_bytes: int = Field(default=16 * 1024 * 1024, ge=1)
    # Batches and optimal searches run on at most this many threads at once (None: one per
    # CPU); their compiled kernels release the GIL, so table queries are answered meanwhile.
    heavy_threads: int | None = Field(default=None, ge=1)
    # Rows per page of GET /tables/{version}/samples.
    samples_page_limit: int = Field(default=1000, ge=1)
    # How often the server checks the store for a newly activated table set.
    table_poll_seconds: float = Field(default=1.0, gt=0)

    @field_validator("build_hands", "build_types", mode="before")
    @classmethod
    def _comma_separated(cls, value: object) -> object:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [name.strip() for name in text.split(",") if name.strip()]
        return value

    @field_validator("build_hands", "build_types")
    @classmethod
    def _no_repeats(cls, value: list[str]) -> list[str]:
        return list(dict.fromkeys(value))

    def build_order(self) -> list[str]:
        """The hands a first start builds when they have no active table set, in order: the
        default hand, then ``build_hands``."""
        return list(dict.fromkeys([self.default_hand, *self.build_hands]))

    def build_plan(self) -> list[tuple[str, str]]:
        """The (hand, grasp type) sets a first start builds after the default hand's planar
        set when they have no active one, in order: each hand of :meth:`build_order` with each
        of ``build_types`` (in :data:`DEFAULT_ORDER`)."""
        kinds = [k for k in DEFAULT_ORDER if k in self.build_types]
        plan = [(hand, kind) for hand in self.build_order() for kind in kinds]
        return [p for p in plan if p != (self.default_hand, DEFAULT_GRASP_TYPE)]

    @field_validator("admin_token", mode="before")
    @classmethod
    def _empty_token_is_none(cls, value: object) -> object:
        if value is None or (isinstance(value, str) and not value.strip()):
            return None
        return value

    def admin_token_bytes(self) -> bytes | None:
        """The admin token as bytes (for ``hmac.compare_digest``), or None when disabled."""
        if self.admin_token is None:
            return None
        return self.admin_token.get_secret_value().encode()


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings from the environment, read once."""
    return Settings()
