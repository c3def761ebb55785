"""Run the training app once per case in one Python process, as ``python scripts/train.py <case>``
would (the app's ``main``, what the script calls, with ``sys.argv`` set), and print, as JSON,
each case's exit status, stdout and stderr. Starting Python, torch and TorchRL once instead of per
case keeps ``tests/test_bad_inputs.py`` fast.

A case that passes validation would start a real run: ``make_agent`` is replaced here (in this
test process only) by one that raises, so such a case fails its row instead of training.

    python tests/train_cases.py <run_root> '[["optim.epochs=true"], ["env=nope"]]'
"""
import contextlib
import io
import json
import sys


def _refuse_to_train(cfg):
    raise RuntimeError("this configuration passed validation: a run would start")


def run_cases(run_root: str, cases: list) -> list:
    import torchrl_attention.training.agent
    from torchrl_attention import app

    # the agent's builder, and the app's own name for it (bound when the app was imported)
    torchrl_attention.training.agent.make_agent = app.make_agent = _refuse_to_train
    results = []
    for i, overrides in enumerate(cases):
        out, err = io.StringIO(), io.StringIO()
        sys.argv = ["train.py", *overrides, f"hydra.run.dir={run_root}/{i}"]
        code = 0
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                app.main()
            except SystemExit as exit_:
                code = exit_.code
        if isinstance(code, str):  # what the interpreter does with sys.exit("message")
            err.write(code + "\n")
            code = 1
        results.append({"case": overrides, "code": code or 0, "stdout": out.getvalue(), "stderr": err.getvalue(),
                        "run_dir": f"{run_root}/{i}"})
    return results


if __name__ == "__main__":
    print(json.dumps(run_cases(sys.argv[1], json.loads(sys.argv[2]))))
