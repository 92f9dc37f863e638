"""Micro-benchmarks of the compiled paths, each beside the path it replaced, in one process.

Usage::

    python benchmarks/micro_bench.py [--spec FAMILY:INDEX ...] [--repeats N]

For MotionBenchMaker pose problems (default ``cage:4 bookshelf_small:5
box:3``) it prints, per problem, medians over ``--repeats`` interleaved
rounds:

* kinematics of 32 random samples: the compiled batch against one Pinocchio
  call per sample from Python [us];
* one random IK start (pose goal, the random-start budget): compiled against
  the Python loop [us];
* the optimiser's distance evaluations of one plan, recorded and replayed,
  with the oriented-box culling on and off [us per evaluation];
* the RRT's hull test of short edges (1 and 4 configurations, first hit):
  the compiled culling against Pinocchio's broad phase [us per call];
* the reported clearance's tightening once per plan [ms].

The README's micro-timings of this stop come from this script.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pinocchio as pin


def _median_us(function, repeats: int, count: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(count):
            function()
        times.append((time.perf_counter() - start) / count)
    return 1e6 * float(np.median(times))


def bench(spec: str, repeats: int) -> None:
    from varplan_pin.bench.mbm import parse_spec, problem_scene
    from varplan_pin.core.bspline import BSplinePath
    from varplan_pin.ends import Pose
    from varplan_pin.geometry import world as collision_module
    from varplan_pin.geometry.verification import tighten_minimum, verify_path
    from varplan_pin.geometry.world import CollisionWorld
    from varplan_pin.kinematics import kernel as kinematics_kernel
    from varplan_pin.kinematics.ik import RANDOM_START_ITERATIONS, STALL_ITERATIONS, solve_ik
    from varplan_pin.planning import planner as planner_module

    scene = problem_scene(parse_spec(spec), goal="pose")
    robot = scene.robot
    world = CollisionWorld(robot, scene.obstacles)
    rng = np.random.default_rng(0)
    qs = np.array([robot.random_configuration(rng) for _ in range(400)])
    kernel = kinematics_kernel.kernel_for(robot)
    print(f"{spec}:")

    model, joints = robot.model, world._moving_list
    batch32 = qs[:32]
    sample_data = world._sample_data(32)

    def python_kinematics():  # CollisionWorld's loop without the extension
        rows = []
        for (sdata, oMi), q in zip(sample_data, batch32, strict=True):
            pin.computeJointJacobians(model, sdata, q)
            rows += [oMi[j].homogeneous for j in joints]
        np.concatenate(rows)

    compiled = _median_us(
        lambda: kernel.joint_placements_and_jacobians(batch32, joints), repeats, 50
    )
    print(
        f"  kinematics of 32 samples: compiled {compiled:.1f} us, "
        f"Python {_median_us(python_kinematics, repeats, 50):.1f} us"
    )

    end = Pose(robot.tool_placement(qs[0]))
    starts = qs[1:41]
    options = {"max_iterations": RANDOM_START_ITERATIONS, "stall_iterations": STALL_ITERATIONS}

    def ik_all():
        for q0 in starts:
            solve_ik(robot, end, q0, **options)

    ik_compiled = _median_us(ik_all, repeats, 1) / len(starts)
    os.environ[kinematics_kernel.DISABLE_VARIABLE] = "1"
    try:
        ik_python = _median_us(ik_all, repeats, 1) / len(starts)
    finally:
        os.environ.pop(kinematics_kernel.DISABLE_VARIABLE)
    print(f"  IK per random start: compiled {ik_compiled:.0f} us, Python {ik_python:.0f} us")

    calls = []
    original = collision_module.CollisionWorld.distance_hits

    def recording(
        self, qs, activation_distance=np.inf, gradient=True, lower_bounds=None, bounds_out=None
    ):
        lower = None if lower_bounds is None else lower_bounds.copy()
        calls.append((self, np.array(qs), float(activation_distance), lower))
        return original(self, qs, activation_distance, gradient, lower_bounds, bounds_out)

    collision_module.CollisionWorld.distance_hits = recording
    try:
        start = time.perf_counter()
        result = planner_module.plan(scene)
        plan_s = time.perf_counter() - start
    finally:
        collision_module.CollisionWorld.distance_hits = original
    plan_world = calls[0][0]
    replay = [
        (plan_world._gather_placements(q), np.empty((0, 0)) if lb is None else lb, a)
        for _, q, a, lb in calls
    ]
    timing = {True: [], False: []}
    for round_ in range(repeats):
        for flag in (True, False) if round_ % 2 else (False, True):
            plan_world._batch.box_culling = flag
            start = time.perf_counter()
            for placements, lower, activation in replay:
                plan_world._batch.evaluate(placements, lower, activation)
            timing[flag].append((time.perf_counter() - start) / len(replay))
    plan_world._batch.box_culling = True
    with_boxes, spheres = (1e6 * float(np.median(timing[f])) for f in (True, False))
    print(
        f"  distance evaluation ({len(replay)} of one plan): with boxes {with_boxes:.0f} us, "
        f"spheres only {spheres:.0f} us, ratio {with_boxes / spheres:.2f}"
    )

    pool = world._hull_pool()
    for n in (1, 4):
        edges = [qs[i : i + n] for i in range(0, 200)]

        def broad_phase(edges=edges):
            for block in edges:
                pin.computeCollisionsInParallel(1, pool, np.asfortranarray(block.T), True, True)

        def culled(edges=edges):
            for block in edges:
                world._batch.first_collision(kernel.joint_placements(block, joints))

        ours = _median_us(culled, repeats, 1) / len(edges)
        theirs = _median_us(broad_phase, repeats, 1) / len(edges)
        print(
            f"  first hull hit of {n} configuration(s): compiled culling {ours:.1f} us, "
            f"broad phase {theirs:.1f} us, ratio {theirs / ours:.2f}"
        )

    spline = BSplinePath(result.control_points, result.order)
    check = scene.options.check_step
    costs = []
    for _ in range(repeats):
        ver = verify_path(world, spline, check, robot.lower, robot.upper)
        start = time.perf_counter()
        tighten_minimum(world, ver)
        costs.append(time.perf_counter() - start)
    print(
        f"  plan {plan_s:.3f} s; tightening the reported clearance: "
        f"{1e3 * float(np.median(costs)):.2f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", nargs="+", default=["cage:4", "bookshelf_small:5", "box:3"])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    from varplan_pin.geometry import batch_distance
    from varplan_pin.kinematics import kernel as kinematics_kernel

    if not (batch_distance.available() and kinematics_kernel.available()):
        raise SystemExit("both C++ extensions are needed (reinstall varplan_pin with a compiler)")
    for spec in args.spec:
        bench(spec, args.repeats)


if __name__ == "__main__":
    main()
