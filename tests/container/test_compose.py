"""The compose test on a worker of its own, where the image is built before the tests start
(see tests/container/test_container.py, which collects it otherwise)."""

from tests.container.compose_check import IMAGES_READY

if IMAGES_READY:
    from tests.container.compose_check import test_compose_two_replicas_share_one_postgres_store

    __all__ = ["test_compose_two_replicas_share_one_postgres_store"]
