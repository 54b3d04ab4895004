"""``POST /grasp/batch``: from the raw body to the JSON answer, off the event loop.

Items are validated one by one (a bad item fails alone), grouped by hand and each group
answered by one vectorised table solve; every answer is serialised by the ``BatchResult``
schema as soon as it is built.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from pydantic import ValidationError

from service.api.body import parse_json_body
from service.api.errors import ApiError, ErrorBody, item_error
from service.api.query import execution_of, pose_of, refused, resolve_hand
from service.api.schemas import BATCH_RESULTS, BatchResult, GraspBatchRequest, GraspRequest
from service.api.served import ServedTable
from service.core.grasp import Refusal, table_grasps

# A result as (item index, status, its JSON by the BatchResult schema). Each answer is
# serialised as soon as it is built: 10,000 answers kept as dicts (a million containers) would
# make the collector walk them all, holding the GIL (and the event loop) for ~0.2 s.
Serialised = tuple[int, int, bytes]


def _result(result: BatchResult) -> Serialised:
    return result["index"], result["status"], BATCH_RESULTS.item.dump_json(result)


def _fail(index: int, exc: ApiError) -> Serialised:
    error = ErrorBody.model_validate(exc.body())
    return _result({"index": index, "status": exc.status, "answer": None, "error": error})


def grasp_table_batch(
    served: ServedTable, indices: list[int], requests: Sequence[GraspRequest], threads: int = 1
) -> list[Serialised]:
    """Table answers for many objects of one hand: one vectorised solve for all of them."""
    results = table_grasps(
        served.table,
        [r.height for r in requests],
        [r.width for r in requests],
        [pose_of(r) for r in requests],
        threads=threads,
        executions=[execution_of(r, served.table.model) for r in requests],
    )
    out = []
    for index, result in zip(indices, results, strict=True):
        if isinstance(result, Refusal):
            out.append(_fail(index, refused(result)))
        else:
            out.append(_result({"index": index, "status": 200, "answer": result, "error": None}))
    return out


def _item(raw: Any) -> GraspRequest:
    try:
        return GraspRequest.model_validate(raw)
    except ValidationError as exc:
        raise item_error(exc.errors()) from None


def grasp_batch(
    items: Sequence[Any],
    *,
    default_hand: str,
    served_for: Callable[[str], ServedTable | None],
    no_table: Callable[[str], ApiError],
    threads: int = 1,
) -> list[Serialised]:
    """Validate every item, group the good ones by hand, answer each group in one solve;
    the serialised results in item order."""
    results: list[Serialised] = []
    groups: dict[str, tuple[list[int], list[GraspRequest]]] = {}
    for index, raw in enumerate(items):
        try:
            request = _item(raw)
            hand = resolve_hand(request.hand, default_hand)
            if request.method != "table":
                raise ApiError(
                    422, "invalid_value", "method must be 'table' in a batch; "
                    "POST /grasp answers 'optimal' for one object", "method",
                )  # fmt: skip
        except ApiError as exc:
            results.append(_fail(index, exc))
            continue
        ids, reqs = groups.setdefault(hand, ([], []))
        ids.append(index)
        reqs.append(request)
    for hand, (ids, reqs) in groups.items():
        served = served_for(hand)
        if served is None:
            missing = no_table(hand)
            results.extend(_fail(i, missing) for i in ids)
        else:
            results.extend(grasp_table_batch(served, ids, reqs, threads))
    results.sort(key=lambda item: item[0])
    return results


def batch_json(results: list[Serialised]) -> bytes:
    """The batch answer (``GraspBatchResponse``): its envelope by the schema around the
    serialised results."""
    succeeded = sum(1 for _, status, _ in results if status == 200)
    empty = BATCH_RESULTS.envelope(len(results), succeeded)  # b'{..."results":[]}'
    return empty[:-2] + b",".join(payload for *_, payload in results) + empty[-2:]


def answer_batch(
    body: bytes,
    content_type: str | None,
    *,
    limit: int,
    default_hand: str,
    served_for: Callable[[str], ServedTable | None],
    no_table: Callable[[str], ApiError],
    threads: int = 1,
    ready: Callable[[], None] = lambda: None,
) -> bytes:
    """``POST /grasp/batch`` from its raw body to its JSON answer: parse, check (``ready``
    raises when the kernels are not), solve, serialise, all of it off the event loop."""
    batch = parse_json_body(GraspBatchRequest, body, content_type)
    ready()
    if len(batch.items) > limit:
        raise ApiError(
            413,
            "too_many_items",
            f"a batch holds at most {limit} items (GRASP_BATCH_LIMIT), got {len(batch.items)}",
            "items",
        )
    results = grasp_batch(
        batch.items, default_hand=default_hand, served_for=served_for, no_table=no_table,
        threads=threads,
    )  # fmt: skip
    return batch_json(results)
