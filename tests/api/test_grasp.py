"""POST /grasp and /grasp/batch: answers verified by forward kinematics, table vs optimal,
the fast answer builder and scalar lookups against the core's vectorised versions."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from offline.partition import SLACK
from service.api.served import Lookup
from service.api.wire import to_wire
from service.core.answer import GraspAnswer, Pose, grasp_answers, row_valid
from service.core.hand.canonical import arrays_for
from service.core.hand.model import load_hand
from service.core.hand.roles import FINGER_ROLES
from service.core.solve.configurations import solve_configurations
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import GraspTable
from service.store import db, repository
from tests.api import minibuild
from tests.api.conftest import make_settings, serve, sqlite_url
from tests.core import reference
from tests.core.urdf_fk import shipped_kinematics

HAND = minibuild.HAND
ARRAYS = arrays_for(HAND)
MODEL = load_hand(HAND)
URDF_FK = shipped_kinematics(HAND)
TIP_RADII = np.array([MODEL.tip(role).radius for role in FINGER_ROLES])
FK_TOL = 1e-6  # m: the solver's contacts are exact up to its Newton tolerance (~1e-9)
(H0, H1), (W0, W1) = minibuild.HEIGHT, minibuild.WIDTH


def pose_matrix(position: Any, orientation: Any) -> np.ndarray:
    """4x4 pose from a position and a quaternion [x, y, z, w], by scipy (the reference)."""
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(orientation, dtype=float)).as_matrix()
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def random_sizes(
    n: int, seed: int, table: GraspTable | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random sizes in the grid (inside the table's feasible domain, if given)."""
    rng = np.random.default_rng(seed)
    h, w = rng.uniform(H0, H1, 20 * n), rng.uniform(W0, W1, 20 * n)
    if table is not None:
        keep = table.feasible(h, w)
        h, w = h[keep], w[keep]
    return h[:n], w[:n]


def random_pose(rng: np.random.Generator) -> dict[str, list[float]]:
    return {
        "position": rng.uniform(-1, 1, 3).tolist(),
        "orientation": Rotation.random(random_state=rng).as_quat().tolist(),
    }


def fingertips_in_object(answer: dict[str, Any], pose: dict[str, Any] | None) -> np.ndarray:
    """The fingertip sphere centres of the returned joints through the hand's URDF (yourdfpy,
    not the project's kinematics), placed by the returned wrist pose, in O (4, 3)."""
    joints = answer["joints"]
    poses = URDF_FK.poses(reference.joint_cfg(joints["name"], joints["position"]))
    palm2tips = reference.tip_centres(MODEL, poses)
    wrist = answer["wrist"]
    frame2palm = pose_matrix(wrist["position"], wrist["orientation"])
    tips = palm2tips @ frame2palm[:3, :3].T + frame2palm[:3, 3]
    if pose is not None:
        assert wrist["frame"] == "world"
        object2world = np.linalg.inv(pose_matrix(pose["position"], pose["orientation"]))
        tips = tips @ object2world[:3, :3].T + object2world[:3, 3]
    else:
        assert wrist["frame"] == "object"
    return tips


def check_fingertips(answer: dict[str, Any], pose: dict[str, Any] | None) -> None:
    w = answer["width"]
    tips = fingertips_in_object(answer, pose)
    x = np.array([-1.0, 1.0, 1.0, 1.0]) * (w / 2 + TIP_RADII)  # thumb, index, middle, ring
    np.testing.assert_allclose(tips[:, 0], x, atol=FK_TOL)
    np.testing.assert_allclose(tips[:, 2], 0.0, atol=FK_TOL)
    # The answer's own fingertip centres are the FK's (in the answer's frame).
    returned = np.array(
        [answer["contacts"][f]["fingertip_centre"] for f in ("thumb", "index", "middle", "ring")]
    )
    if pose is not None:
        object2world = np.linalg.inv(pose_matrix(pose["position"], pose["orientation"]))
        returned = returned @ object2world[:3, :3].T + object2world[:3, 3]
    np.testing.assert_allclose(returned, tips, atol=FK_TOL)


@pytest.mark.parametrize("with_pose", [False, True])
def test_answers_for_random_sizes_pass_forward_kinematics(
    shared_client: TestClient, mini_table: GraspTable, with_pose: bool
) -> None:
    rng = np.random.default_rng(7)
    heights, widths = random_sizes(60, seed=3 if with_pose else 4, table=mini_table)
    ok = 0
    for h, w in zip(heights.tolist(), widths.tolist(), strict=True):
        pose = random_pose(rng) if with_pose else None
        body: dict[str, Any] = {"height": h, "width": w}
        if pose is not None:
            body["object_pose"] = pose
        r = shared_client.post("/grasp", json=body)
        if r.status_code == 422:  # even refined, the table may miss the ranges near an edge
            assert r.json()["error"] == "ungraspable", r.json()
            continue
        assert r.status_code == 200, r.json()
        answer = r.json()
        assert answer["valid"] and answer["within_limits"] and answer["table_version"] == 1
        assert answer["height"] == h and answer["width"] == w
        assert answer["allowed_height"] >= h
        check_fingertips(answer, pose)
        ok += 1
    assert ok >= 0.9 * len(heights)


def test_optimal_method_passes_forward_kinematics(shared_client: TestClient) -> None:
    pose = random_pose(np.random.default_rng(1))
    r = shared_client.post(
        "/grasp",
        json={"height": 0.025, "width": 0.05, "method": "optimal", "object_pose": pose},
    )
    assert r.status_code == 200, r.json()
    answer = r.json()
    # The search also started from the active table's P_T-C, so the answer names that set.
    assert answer["method"] == "optimal" and answer["table_version"] == 1
    check_fingertips(answer, pose)


def test_table_quality_close_to_optimal_off_grid(
    shared_client: TestClient, mini_table: GraspTable
) -> None:
    heights, widths = random_sizes(16, seed=11, table=mini_table)
    ratios = []
    for h, w in zip(heights.tolist(), widths.tolist(), strict=True):
        table = shared_client.post("/grasp", json={"height": h, "width": w})
        if table.status_code != 200:
            continue
        best = shared_client.post("/grasp", json={"height": h, "width": w, "method": "optimal"})
        assert best.status_code == 200
        ratios.append(table.json()["quality"]["q"] / best.json()["quality"]["q"])
    assert len(ratios) >= 12
    # The mini table's 10 mm grid leaves half of these sizes to the short refinement climb,
    # which stops at the first good valid point near the surfaces' one; the 1 mm default
    # build does much better (its off-grid Q ratios: bench/bench_build.py, docs/performance.md).
    assert np.median(ratios) >= 0.95
    assert min(ratios) >= 0.5


def test_batch_equals_one_by_one(shared_client: TestClient) -> None:
    rng = np.random.default_rng(5)
    heights, widths = random_sizes(20, seed=9)
    items: list[Any] = []
    for k, (h, w) in enumerate(zip(heights.tolist(), widths.tolist(), strict=True)):
        item: dict[str, Any] = {"height": h, "width": w}
        if k % 3 == 0:
            item["object_pose"] = random_pose(rng)
        items.append(item)
    items += [{"height": 0.5, "width": 0.04}, {"height": "x"}, [1], {"height": 0.02,
              "width": 0.04, "method": "optimal"}, {"height": 0.02, "width": 0.04,
              "hand": "nope"}]  # fmt: skip
    r = shared_client.post("/grasp/batch", json={"items": items})
    assert r.status_code == 200
    body = r.json()
    assert body["count"] == len(items) == len(body["results"])
    assert [res["index"] for res in body["results"]] == list(range(len(items)))
    for item, res in zip(items, body["results"], strict=True):
        if isinstance(item, dict) and item.get("method") == "optimal":
            continue  # batches are table-only
        single = shared_client.post("/grasp", json=item)
        assert res["status"] == single.status_code
        if single.status_code == 200:
            assert res["answer"] == single.json() and res["error"] is None
        else:
            assert res["answer"] is None and res["error"]["error"] == single.json()["error"]
            assert res["error"]["field"] == single.json()["field"]
    assert body["succeeded"] == sum(res["status"] == 200 for res in body["results"])
    codes = [res["error"]["error"] for res in body["results"][-5:]]
    assert codes == ["out_of_range", "invalid_value", "invalid_body", "invalid_value",
                     "unknown_hand"]  # fmt: skip


def test_oversized_batch_is_413(shared_client: TestClient) -> None:
    items = [{"height": 0.02, "width": 0.04}] * 51  # the test settings' limit is 50
    r = shared_client.post("/grasp/batch", json={"items": items})
    assert r.status_code == 413
    assert r.json()["error"] == "too_many_items" and r.json()["field"] == "items"


# --- the fast paths against the core ----------------------------------------------------------


def test_answer_builder_matches_numpy_and_scipy(mini_table: GraspTable) -> None:
    from scipy.spatial.transform import Rotation

    model = load_hand(HAND)
    heights, widths = random_sizes(30, seed=2, table=mini_table)
    refs = mini_table.reference_points(heights, widths)
    configs = solve_configurations(HAND, heights, widths, refs)
    rng = np.random.default_rng(0)
    for world in (None, random_pose(rng)):
        m = np.eye(4)
        pose = None
        if world is not None:
            m[:3, :3] = Rotation.from_quat(world["orientation"]).as_matrix()
            m[:3, 3] = world["position"]
            pose = Pose.from_position_quaternion(world["position"], world["orientation"])
        answers = grasp_answers(
            model, configs, method="table", table_version=3, regions=[2] * 30,
            world_from_object=pose,
        )  # fmt: skip
        for k, got in enumerate(map(to_wire, answers)):
            rot = m[:3, :3] @ configs.wrist_rotation[k]
            quat = Rotation.from_matrix(rot).as_quat()
            q_got = np.array(got["wrist"]["orientation"])
            assert min(np.abs(q_got - quat).max(), np.abs(q_got + quat).max()) < 1e-12
            np.testing.assert_allclose(
                got["wrist"]["position"], m[:3, :3] @ configs.wrist_position[k] + m[:3, 3],
                atol=1e-12,
            )  # fmt: skip
            for f, role in enumerate(["thumb", "index", "middle", "ring"]):
                np.testing.assert_allclose(
                    got["contacts"][role]["point"],
                    m[:3, :3] @ configs.contacts[k, f] + m[:3, 3], atol=1e-12,
                )  # fmt: skip
            assert got["wrist"]["frame"] == ("object" if world is None else "world")
            assert got["joints"]["position"] == configs.joints[k].tolist()
            assert got["valid"] == bool(configs.valid[k])
            assert got["region"] == 2 and got["table_version"] == 3


def assert_same(got: Any, expected: Any, path: str = "") -> None:
    if isinstance(expected, dict):
        assert set(got) == set(expected), path
        for key in expected:
            assert_same(got[key], expected[key], f"{path}.{key}")
    elif isinstance(expected, list):
        assert len(got) == len(expected), path
        for k, (a, b) in enumerate(zip(got, expected, strict=True)):
            assert_same(a, b, f"{path}[{k}]")
    elif isinstance(expected, float) and not isinstance(expected, bool):
        assert got == pytest.approx(expected, abs=1e-12), path
    else:
        assert got == expected, path


def ragged(table: GraspTable) -> GraspTable:
    """The mini table with a ragged domain: a width infeasible, others with gaps."""
    n_w = len(table.domain["widths"])
    runs = [[[0, 7]], [[1, 4]], [], [[0, 2], [4, 3]], [[2, 5]], [[0, 7]], [[0, 3]]][:n_w]
    return dataclasses.replace(table, version=99, domain={**table.domain, "runs": runs})


GRID_H = np.round(H0 + minibuild.STEP * np.arange(7), 12).tolist()
GRID_W = np.round(W0 + minibuild.STEP * np.arange(7), 12).tolist()


def reference_locate(table: GraspTable, h: float, w: float) -> Lookup:
    """The lookup rules written out plainly (slow reference for the compiled ``locate``)."""
    (h0, h1, _), (w0, w1, _) = table.grid["height"], table.grid["width"]
    in_grid = h0 - 1e-12 <= h <= h1 + 1e-12 and w0 - 1e-12 <= w <= w1 + 1e-12
    heights = np.asarray(table.domain["heights"])
    widths = np.asarray(table.domain["widths"])

    def cell(axis: np.ndarray, x: float) -> tuple[int, int]:
        near = np.flatnonzero(np.abs(axis - x) <= 1e-9)
        if near.size:
            return int(near[0]), int(near[0])
        above = int(np.clip(np.searchsorted(axis, x), 0, axis.size - 1))
        return max(above - 1, 0), above

    mask = np.zeros((heights.size, widths.size), bool)
    for j, runs in enumerate(table.domain["runs"]):
        for first, count in runs:
            mask[first : first + count, j] = True
    (i0, i1), (j0, j1) = cell(heights, h), cell(widths, w)
    feasible = in_grid and bool(mask[i0, j0] and mask[i0, j1] and mask[i1, j0] and mask[i1, j1])
    ceiling = [np.nan if c is None else c for c in table.domain["part3_ceiling"]]
    if j0 == j1 or w <= widths[0] or w >= widths[-1]:
        c = ceiling[j1] if w > widths[0] else ceiling[0]
    else:
        a = (w - widths[j0]) / (widths[j1] - widths[j0])
        c = ceiling[j0] + a * (ceiling[j1] - ceiling[j0])
    part = 3 if not np.isnan(c) and h <= c + 1e-12 else 2
    for p in (part, 5 - part):  # the other part's region where the computed one has none
        for r in table.regions:
            (hl, hh), (wl, wh) = r.bounds["height"], r.bounds["width"]
            if r.bounds.get("part", 3) == p and hl <= h < hh and wl <= w < wh:
                t = np.array([h * h, w * w, h * w, h, w, 1.0])
                ref = t @ r.coefficients()
                return Lookup(in_grid, feasible, r.index, (ref[0], ref[1], ref[2]))
    return Lookup(in_grid, feasible, -1, None)


@settings(max_examples=300, deadline=None)
@given(
    h=st.one_of(st.floats(H0 - 0.01, H1 + 0.01), st.sampled_from(GRID_H)),
    w=st.one_of(st.floats(W0 - 0.01, W1 + 0.01), st.sampled_from(GRID_W)),
    which=st.sampled_from(["mini", "ragged"]),
)
def test_compiled_lookup_follows_the_rules(
    mini_table: GraspTable, h: float, w: float, which: str
) -> None:
    table = mini_table if which == "mini" else ragged(mini_table)
    got, expected = table.locate(h, w), reference_locate(table, h, w)
    assert (got.in_grid, got.feasible, got.region) == (
        expected.in_grid,
        expected.feasible,
        expected.region,
    )
    many = table.locate_many([h], [w])
    assert (many.in_grid[0], many.feasible[0], many.region[0]) == (
        got.in_grid,
        got.feasible,
        got.region,
    )
    if expected.reference is None:
        assert got.reference is None
        assert np.isnan(many.reference[0]).all()
    else:
        assert got.reference is not None
        np.testing.assert_allclose(got.reference, expected.reference, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(many.reference[0], got.reference)


def test_mini_table_has_regions_of_both_parts(
    mini_table: GraspTable, seeded_template: Path
) -> None:
    # The property test above is only as good as the layouts it sees.
    fitted = [r for r in mini_table.regions if r.coef_x]
    assert len(fitted) >= 2
    assert {r.bounds.get("part", 3) for r in fitted} == {2, 3}
    # And the parts are the paper's (§2.5), checked on every feasible grid sample by solving
    # its optimal P_T-C again, asking SLACK more free height: where the table serves it from
    # part 2, Q is limited by the height (it drops, Q_height < 1); from part 3, Q does not
    # depend on the height (the hand leaves more room than asked: Q and Q_height = 1 stay).
    engine = db.make_engine(sqlite_url(seeded_template))
    try:
        with db.make_session_factory(engine)() as session:
            margin = repository.get_table_set(session, mini_table.version).params["height_margin"]
            samples = repository.load_sample_columns(session, mini_table.version)
    finally:
        engine.dispose()
    feasible = samples["feasible"]
    h, w, q = samples["height"][feasible], samples["width"][feasible], samples["q"][feasible]
    ref = np.stack([samples[f"ref_{c}"][feasible] for c in "xyz"], axis=1)
    part_of = {r.index: r.bounds.get("part", 3) for r in fitted}
    part = np.array([part_of[mini_table.locate(a, b).region] for a, b in zip(h, w, strict=True)])
    quality = QualityParams.from_dict(mini_table.quality)
    asked = solve_configurations(mini_table.model, h + margin, w, ref, quality)
    np.testing.assert_allclose(asked.q, q, rtol=1e-12)  # the sweep's optimum, solved again
    more = solve_configurations(mini_table.model, h + margin + SLACK, w, ref, quality)
    assert (part == 2).any() and (part == 3).any()
    limited = more.q < asked.q
    wrong = [
        (float(h[k]), float(w[k]), int(part[k])) for k in np.flatnonzero(limited != (part == 2))
    ]
    assert not wrong, f"(height, width, part) where Q does not behave as its part: {wrong}"
    assert (more.quality[part == 2, 3] < 1.0).all()
    assert (more.quality[part == 3, 3] == 1.0).all()
    np.testing.assert_array_equal(more.q[part == 3], asked.q[part == 3])


def test_every_grasp_body_goes_through_the_route(
    seeded_url: str, mini_table: GraspTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # One HTTP path: answers and refusals alike come from the route, under its template.
    from service.api.routers import grasp as route_module

    calls: list[int] = []
    original = route_module.read_body

    async def counted(*args: Any) -> Any:
        calls.append(1)
        return await original(*args)

    monkeypatch.setattr(route_module, "read_body", counted)
    rng = np.random.default_rng(3)
    heights, widths = random_sizes(4, seed=8, table=mini_table)
    bodies: list[Any] = [{"height": h, "width": w} for h, w in zip(heights, widths, strict=True)]
    bodies += [
        {"height": 0.03, "width": 0.04, "object_pose": random_pose(rng)},
        {"height": 0.5, "width": 0.04},  # out of range
        {"height": 0.07, "width": 0.08},  # ungraspable
        {"height": "x", "width": 0.04},
        [1],
    ]
    with serve(make_settings(seeded_url)) as client:
        statuses = [client.post("/grasp", json=body).status_code for body in bodies]
        metrics = client.get("/metrics").text
    assert calls == [1] * len(bodies)
    assert statuses[-4:] == [422, 422, 422, 422]
    for status in set(statuses):
        line = f'grasp_http_requests_total{{method="POST",route="/grasp",status="{status}"}}'
        assert f"{line} {float(statuses.count(status))}" in metrics, metrics
    assert 'route="unmatched"' not in metrics.replace('route="unmatched",status="404"', "")


@pytest.mark.parametrize("climb_evaluations", [None, 1])
def test_one_call_table_path_equals_its_steps(
    mini_table: GraspTable, monkeypatch: pytest.MonkeyPatch, climb_evaluations: int | None
) -> None:
    """``table_grasp``'s one compiled call (solve, the climb where the row is not valid, and
    the postures) gives the answer the separate steps give: ``solve_one``, then
    ``climb_configuration`` where its row is not valid, then ``grasp_postures`` under the
    request's execution, posed in the world. Where the climb misses too (every time, with a
    one-evaluation climb), the deferred query starts from the table's own row."""
    from service.core.answer import row_answer
    from service.core.grasp import Deferred, table_grasp
    from service.core.hand.model import Execution
    from service.core.postures.compute import grasp_postures
    from service.core.search.optimal import SearchParams
    from service.core.table import grasp_table

    if climb_evaluations is not None:
        short = SearchParams(
            grasp_table.REFINE_SEARCH.first_step, grasp_table.REFINE_SEARCH.last_step, 1
        )
        monkeypatch.setattr(grasp_table, "REFINE_SEARCH", short)
    model = mini_table.model
    asked = Execution(clearance=0.015, force=2.5, stiffness=3.0)
    rng = np.random.default_rng(7)
    heights, widths = random_sizes(400, seed=5, table=mini_table)
    seen = {"table": 0, "climbed": 0, "deferred": 0}
    for k, (h, w) in enumerate(zip(heights.tolist(), widths.tolist(), strict=True)):
        execution = asked if k % 2 else None
        world = random_pose(rng)
        pose = Pose.from_position_quaternion(world["position"], world["orientation"])
        region, solved = mini_table.solve_one(h, w)
        if region < 0:
            continue
        row = solved.tolist()
        got = table_grasp(mini_table, h, w, pose=pose, full_search=False, execution=execution)
        kind = "table"
        if not row_valid(row, h):
            row = grasp_table.climb_configuration(mini_table, h, w, solved).tolist()
            kind = "climbed"
            if not row_valid(row, h):
                assert isinstance(got, Deferred) and got.start == solved.tolist()
                assert got.pose == pose and got.execution == execution
                seen["deferred"] += 1
                continue
        used = model.execution if execution is None else execution
        postures = grasp_postures(model, row, h, w, used)
        expected = row_answer(
            model, row, h, w, method="table", table_version=mini_table.version, region=region,
            pose=pose, execution=execution,
            physics=mini_table.region_physics(region, execution), postures=postures,
        )  # fmt: skip
        assert got == expected
        seen[kind] += 1
    assert seen["table"] >= 100, seen
    if climb_evaluations is None:
        assert seen["climbed"] >= 3, seen
    else:
        assert seen["climbed"] == 0 and seen["deferred"] >= 3, seen


def test_answer_json_follows_the_schema(mini_table: GraspTable) -> None:
    """orjson writes the bytes the schema's own serialiser writes, and a solved answer's
    validate against the schema; an unsolved row's NaN postures are null in both."""
    from service.api.wire import ANSWER, answer_json
    from service.core.grasp import table_grasp

    heights, widths = random_sizes(20, seed=6, table=mini_table)
    rng = np.random.default_rng(1)
    answers: list[Any] = []
    for h, w in zip(heights.tolist(), widths.tolist(), strict=True):
        world = random_pose(rng)
        pose = Pose.from_position_quaternion(world["position"], world["orientation"])
        for p in (None, pose):
            answer = table_grasp(mini_table, h, w, pose=p)
            if isinstance(answer, GraspAnswer):
                answers.append(answer)
    unsolved = solve_configurations(HAND, [0.5], [0.5], np.zeros((1, 3)))
    answers += grasp_answers(MODEL, unsolved, method="table")
    assert len(answers) >= 20 and np.isnan(answers[-1].pregrasp[0])
    for answer in answers:
        data = answer_json(answer)
        # the same bytes as the schema's serialiser of the same answer: key order, numbers
        assert data == ANSWER.dump_json(to_wire(answer))
        if answer.valid:
            ANSWER.validate_json(data, strict=True)
    assert json.loads(answer_json(answers[-1]))["postures"]["pregrasp"]["position"][0] is None
