"""What grading by capability costs a correct solution: plain calls beside judged ones.

    python benchmarks/bench_judge.py [--calls 8] [--no-sandbox]

For two correct student functions — a plain-Python forward kinematics that spends about
0.14 s a call (loops over lists, no numpy), and a UR5e Newton–Raphson inverse kinematics of
100 iterations (Modern Robotics ch. 6, written with numpy and labkit's Lie-group helpers) —
it times, in one run on this machine:

* ``plain``: the function called in this process;
* ``proxy``: the same function loaded fresh in the student's process (the closure of the
  code, ``python -S`` in bubblewrap unless ``--no-sandbox``) and called from the judge's side
  through a proxy, as an nbgrader ``assert`` test calls it;
* ``check``: the same through ``run_calls`` in the student's process (each call in a forked
  child under time limits), as labkit's checks call it;

and prints seconds per call and the ratio to plain. The process's start and the closure's
loading are printed apart (paid once per notebook). Nothing watches the calls, so the ratio
is the transport's cost only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import textwrap
import time

import numpy as np

from labkit.grading import sandbox
from labkit.grading.capability import closure, kit
from labkit.grading.capability.link import StudentProcess

SLOW_FK = textwrap.dedent("""
    import math

    def _mul(A, B):
        return [[sum(A[i][k] * B[k][j] for k in range(4)) for j in range(4)] for i in range(4)]

    def slow_fk(theta):
        # A 6R chain by hand, every product in plain Python, repeated to cost ~0.1-0.2 s a call.
        for _ in range(1200):
            T = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
            for q in theta:
                c, s = math.cos(q), math.sin(q)
                T = _mul(T, [[c, -s, 0, 0.1], [s, c, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]])
        return T
""")

IK = textwrap.dedent("""
    import numpy as np
    import labkit as lk

    W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095
    M = np.array([[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1]], dtype=float)
    S = np.array([[0, 0, 1, 0, 0, 0], [0, 1, 0, -H1, 0, 0], [0, 1, 0, -H1, 0, L1],
                  [0, 1, 0, -H1, 0, L1 + L2], [0, 0, -1, -W1, L1 + L2, 0],
                  [0, 1, 0, H2 - H1, 0, L1 + L2]], dtype=float).T

    def _fk(theta):
        T = np.eye(4)
        for i in range(6):
            T = T @ lk.exp_se3(S[:, i], theta[i])
        return T @ M

    def _jacobian(theta):
        J, T = np.zeros((6, 6)), np.eye(4)
        for i in range(6):
            J[:, i] = lk.adjoint(T) @ S[:, i]
            T = T @ lk.exp_se3(S[:, i], theta[i])
        return J

    def ik_ur5e(T_target, theta0):
        # Newton-Raphson in the space frame, a fixed 100 iterations (MR Algorithm 6.x)
        theta = np.array(theta0, dtype=float)
        for _ in range(100):
            Tsb = _fk(theta)
            Vb = lk.log_se3(np.linalg.inv(Tsb) @ T_target)
            Vs = lk.adjoint(Tsb) @ np.concatenate(Vb) if isinstance(Vb, tuple) else lk.adjoint(Tsb) @ Vb
            theta = theta + np.linalg.pinv(_jacobian(theta)) @ Vs
        return theta
""")


def _time(fn, args, n) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=8)
    parser.add_argument("--no-sandbox", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    bwrap = None if args.no_sandbox else sandbox.find()
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores, student's process "
          f"{'in bubblewrap' if bwrap else 'unsandboxed'}")
    theta = [0.1, -0.4, 0.7, 0.2, -0.3, 0.5]
    with tempfile.TemporaryDirectory() as tmp:
        os.chmod(tmp, 0o755)
        kit.student_kit(tmp)
        argv = kit.command(tmp, ("numpy",))
        if bwrap:
            argv = sandbox.Sandbox(bwrap, readable=(tmp, *kit.allowed_paths(("numpy",))),
                                   masked=kit.masked_dirs()).wrap(argv)
        ns: dict = {}
        exec(compile(SLOW_FK + IK, "<bench>", "exec"), ns)  # noqa: S102 - the benchmark's own code
        target = ns["_fk"](np.array(theta))
        cases = {"slow_fk (plain Python)": ("slow_fk", (theta,)),
                 "ik_ur5e (100 Newton-Raphson steps)": ("ik_ur5e", (target, np.zeros(6) + 0.2))}
        code = closure.extract([(0, SLOW_FK), (1, IK)], {"slow_fk", "ik_ur5e"})
        t0 = time.perf_counter()
        sp = StudentProcess(argv, code.to_json(), call_timeout=60)
        sp.start()
        started = time.perf_counter() - t0
        print(f"start the student's process and load the closure: {started:.2f} s (once per notebook)\n")
        print(f"{'function':38s} {'plain':>9s} {'proxy':>9s} {'check':>9s}  proxy/plain  check/plain")
        try:
            for label, (name, a) in cases.items():
                plain = statistics.median(_time(ns[name], a, args.calls))
                proxy = sp.get(name)
                judged = statistics.median(_time(proxy, a, args.calls))
                t = time.perf_counter()
                calls = sp.run_calls(proxy, [a] * args.calls, timeout=30, budget=600)
                check = (time.perf_counter() - t) / args.calls
                assert all(c.status == "ok" for c in calls), calls[0]
                print(f"{label:38s} {plain:8.4f}s {judged:8.4f}s {check:8.4f}s  {judged / plain:10.2f}x"
                      f"  {check / plain:10.2f}x")
        finally:
            sp.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
