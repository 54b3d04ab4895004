"""``POST /grasp/batch``: from the raw body to the JSON answer, off the event loop.

Items are validated one by one (a bad item fails alone), grouped by hand and each group
answered by one vectorised table solve; every answer is serialised by the ``BatchResult``
schema as soon as it is built.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from pydantic import ValidationError

from service.api.body import parse_json_body
from service.api.errors import ApiError, ErrorBody, item_error
from service.api.query import execution_of, pose_of, refused, resolve_hand
from service.api.schemas import BATCH_RESULTS, BatchResult, GraspBatchRequest, GraspRequest
from service.api.served import ServedTable
from service.api.wire import answer_json
from service.core.grasp import Refusal, table_grasps
from service.core.hand.roles import DEFAULT_GRASP_TYPE, DEFAULT_ORDER

# A result as (item index, status, its JSON in the BatchResult schema's layout). Each answer is
# serialised as soon as it is built (service.core.grasp.table_grasps): 10,000 answers kept,
# with their lists and the wire dicts made to write them, would make the collector walk them
# all, holding the GIL (and the event loop) for long enough to stall table queries.
Serialised = tuple[int, int, bytes]


def _result(result: BatchResult) -> Serialised:
    return result["index"], result["status"], BATCH_RESULTS.item.dump_json(result)


def _fail(index: int, exc: ApiError) -> Serialised:
    error = ErrorBody.model_validate(exc.body())
    return _result({"index": index, "status": exc.status, "answer": None, "error": error})


def grasp_table_batch(
    served: ServedTable, indices: list[int], requests: Sequence[GraspRequest], threads: int = 1
) -> list[Serialised]:
    """Table answers for many objects of one hand: one vectorised solve for all of them, each
    answer serialised as it is built."""
    results = table_grasps(
        served.table,
        [r.height for r in requests],
        [r.width for r in requests],
        [pose_of(r) for r in requests],
        threads=threads,
        executions=[execution_of(r, served.table.model) for r in requests],
    )
    out: list[Serialised] = []
    for index, result in zip(indices, results, strict=True):
        if len(out) % YIELD_EVERY == 0:
            time.sleep(0)  # hand the GIL to the event loop (why: YIELD_EVERY)
        if isinstance(result, Refusal):
            out.append(_fail(index, refused(result)))
        else:
            item = {"index": index, "status": 200, "answer": result, "error": None}
            out.append((index, 200, answer_json(item)))  # BatchResult's keys, in its order
    return out


def _item(raw: Any) -> GraspRequest:
    try:
        return GraspRequest.model_validate(raw)
    except ValidationError as exc:
        raise item_error(exc.errors()) from None


ServedFor = Callable[[str, str], ServedTable | None]  # (hand, grasp type) → its served set
NoTable = Callable[[str, str], ApiError]


def grasp_batch(
    items: Sequence[Any],
    *,
    default_hand: str,
    served_for: ServedFor,
    no_table: NoTable,
    threads: int = 1,
) -> list[Serialised]:
    """Validate every item, group the good ones by hand and grasp type, answer each group in
    one solve; the serialised results in item order. Items without a grasp type take the
    first of :data:`DEFAULT_ORDER` whose served set answers them, as ``POST /grasp``."""
    results: list[Serialised] = []
    groups: dict[tuple[str, str | None], tuple[list[int], list[GraspRequest]]] = {}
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
        ids, reqs = groups.setdefault((hand, request.grasp_type), ([], []))
        ids.append(index)
        reqs.append(request)
    for (hand, kind), (ids, reqs) in groups.items():
        if kind is None:
            results.extend(_by_default_order(hand, ids, reqs, served_for, no_table, threads))
            continue
        served = served_for(hand, kind)
        if served is None:
            missing = no_table(hand, kind)
            results.extend(_fail(i, missing) for i in ids)
        else:
            results.extend(grasp_table_batch(served, ids, reqs, threads))
    results.sort(key=lambda item: item[0])
    return results


def _by_default_order(
    hand: str,
    ids: list[int],
    reqs: list[GraspRequest],
    served_for: ServedFor,
    no_table: NoTable,
    threads: int,
) -> list[Serialised]:
    """Each item by the first grasp type of :data:`DEFAULT_ORDER` whose served set answers
    it; where none does, the default type's refusal."""
    pending = dict(zip(ids, reqs, strict=True))
    refusals: dict[int, Serialised] = {}
    out: list[Serialised] = []
    for kind in DEFAULT_ORDER:
        served = served_for(hand, kind)
        if served is None:
            if kind == DEFAULT_GRASP_TYPE:  # the default type's set is required
                missing = no_table(hand, kind)
                return [_fail(i, missing) for i in ids]
            continue
        answered = grasp_table_batch(served, list(pending), list(pending.values()), threads)
        for item in answered:
            index, status, _ = item
            if status == 422:  # a refusal of the size: the next type may take it
                refusals.setdefault(index, item)
            else:
                out.append(item)
                del pending[index]
        if not pending:
            break
    out.extend(refusals[i] for i in pending)
    return out


# Answers a batch builds between two offers of the GIL to other threads (each far shorter than
# the switch interval).
# Building them is Python: a thread waiting for the GIL gets it only at a forced switch
# (every GRASP switch interval, 1 ms), and where two batches build side by side the event loop
# competes with both at every one of a request's GIL hand-overs (each socket call, each
# compiled kernel): table queries waited far past their target (``bench/bench_load.py``).
YIELD_EVERY = 4

# Bytes per piece of a batch answer (a 10,000-item answer is tens of MB).
CHUNK_BYTES = 1 << 18


def batch_chunks(results: list[Serialised]) -> list[bytes]:
    """The batch answer (``GraspBatchResponse``) in pieces of about ``CHUNK_BYTES``: its
    envelope by the schema around the serialised results.

    Why pieces: the event loop writes a response to its socket in one call per piece, and a
    large one in one piece (with the copies h11 and asyncio make of it) held the loop, and every
    table query waiting on it, long enough to show in their latency; one join of them all held
    the GIL as long."""
    succeeded = sum(1 for _, status, _ in results if status == 200)
    empty = BATCH_RESULTS.envelope(len(results), succeeded)  # b'{..."results":[]}'
    chunks = [empty[:-2]]
    group: list[bytes] = []
    size = 0
    for k, (*_, payload) in enumerate(results):
        group.append(payload if k == 0 else b"," + payload)
        size += len(payload) + 1
        if size >= CHUNK_BYTES:
            chunks.append(b"".join(group))
            group, size = [], 0
    if group:
        chunks.append(b"".join(group))
    chunks.append(empty[-2:])
    return chunks


def answer_batch(
    body: bytes,
    content_type: str | None,
    *,
    limit: int,
    default_hand: str,
    served_for: ServedFor,
    no_table: NoTable,
    threads: int = 1,
    ready: Callable[[], None] = lambda: None,
) -> list[bytes]:
    """``POST /grasp/batch`` from its raw body to its JSON answer (:func:`batch_chunks`'s
    pieces): parse, check (``ready`` raises when the kernels are not), solve, serialise, all
    of it off the event loop."""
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
    return batch_chunks(results)
