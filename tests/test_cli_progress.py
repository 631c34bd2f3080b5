"""Progress of the long CLI commands (issue 13, part 5): ``solve`` prints one solver line per iteration on stderr
(stdout stays JSON), ``evaluate`` / ``compare`` show a progress bar over the trials; each can be switched off."""

import json
import re

from wam_ofc_gym.cli import main

ITER = re.compile(r"^iter +(\d+) +cost (\S+) .* mu (\S+) +alpha (\S+) ", re.M)


def test_solve_prints_a_line_per_iteration_on_stderr(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["solve", "--out", str(out), "--max-iter", "3", "--no-multires"]) == 1  # 3 iterations: not converged
    cap = capsys.readouterr()
    rows = ITER.findall(cap.err)
    assert [int(r[0]) for r in rows] == [1, 2, 3]
    costs = [float(r[1]) for r in rows]
    res = json.loads(cap.out)  # stdout is the JSON alone
    assert res["iterations"] == 3 and abs(res["cost"] - costs[-1]) <= 1e-8 * costs[-1]
    assert all(float(r[2]) >= 0 and 0 < float(r[3]) <= 1 for r in rows)

    assert main(["solve", "--out", str(out), "--max-iter", "3", "--no-multires", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert cap.err == "" and json.loads(cap.out)["cost"] == res["cost"]  # the same solve, silent

    assert main(["evaluate", str(out), "--trials", "2", "--no-noise"]) == 0
    cap = capsys.readouterr()
    assert "evaluate" in cap.err and "2/2" in cap.err
    assert json.loads(cap.out)["n_trials"] == 2
    assert main(["evaluate", str(out), "--trials", "2", "--no-noise", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""
