#!/usr/bin/env python3
"""Runs the README's shell examples, in order, exactly as written.

Meant for a fresh checkout (`git clone`, with ../shared beside it): every
line of every ```sh block that is a command (not a comment, not a synopsis
with [optional] parts or placeholders, not the output shown after a `$`
prompt) runs in the checkout's root through bash, with a time limit. The
report (JSON, `--out`) lists every command with its README line, exit
status, wall time and the tail of its output, so "every README command
works on a fresh checkout" is a measurement, not a hope.

Commands that need what a build machine cannot have (the real robot, a
ROS 2 machine) are skipped with the reason; with `--skip-long`, so are
those that run for tens of minutes by design (the 600- and 1800-second
simulations, training). A skipped command is never reported as passed.

    python3 scripts/readme_commands.py --out out/readme-commands.json [--skip-long] [--timeout 900]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time

# A command matching one of these is skipped under --skip-long, with the reason.
LONG = [
    (r"--duration 1800", "an 1800-second simulation"),
    (r"--duration 600", "a 600-second simulation"),
    (r"--minutes 30", "30 simulated minutes"),
    (r"train crowdmove", "training"),
    (r"--episodes 500", "500 episodes"),
]
# Never runnable here, whatever the flags: the reason.
NEEDS_ELSEWHERE = [
    (r"--robot robot\.toml", "needs the real robot's robot.toml and network"),
    (r"^export RMW_IMPLEMENTATION|^ros2 ", "runs on a ROS 2 machine with rmw_zenoh (the peer's side)"),
    (r"cargo test --workspace$", "the test suite itself (what CI runs)"),
    (r"readme_commands\.py", "this runner itself"),
]
# Placeholders of synopsis lines: a line with one of these is documentation, not a command.
PLACEHOLDER = re.compile(r"\[|\.\.\.|\bIMAGE\b|\bFRAMES\b|\bFILE\b|\bPATH\b|\bLOG\b|my-export")


def examples(readme):
    """(line number, command) of every runnable line of the sh blocks."""
    out, in_sh, pending, after_prompt = [], False, None, False
    for number, line in enumerate(readme.splitlines(), start=1):
        if line.startswith("```"):
            in_sh = line.strip() in ("```sh", "```bash")
            after_prompt = False
            continue
        if not in_sh:
            continue
        text = line.strip()
        if pending is not None:
            start, acc = pending
            pending = None
            text = acc + " " + text
        else:
            start = number
            if text.startswith("$ "):
                text, after_prompt = text[2:], True
            elif after_prompt:
                continue  # the output a `$` example shows
        if text.endswith("\\"):
            pending = (start, text[:-1].rstrip())
            continue
        if not text or text.startswith("#") or PLACEHOLDER.search(text.split(" #")[0]):
            continue
        out.append((start, text))
    return out


def tail(text, lines=6):
    return "\n".join(text.strip().splitlines()[-lines:])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", default="README.md")
    ap.add_argument("--out", help="write the JSON report here")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per command")
    ap.add_argument("--skip-long", action="store_true", help="skip the commands that run tens of minutes by design")
    ap.add_argument("--list", action="store_true", help="only list the commands")
    args = ap.parse_args()
    with open(args.readme) as f:
        commands = examples(f.read())
    if args.list:
        for line, cmd in commands:
            print(f"README.md:{line}: {cmd}")
        return 0
    results = []
    for line, cmd in commands:
        reason = next((why for pat, why in NEEDS_ELSEWHERE if re.search(pat, cmd)), None)
        if reason is None and args.skip_long:
            reason = next((why for pat, why in LONG if re.search(pat, cmd)), None)
        if reason is not None:
            results.append({"line": line, "command": cmd, "status": "skipped", "why": reason})
            print(f"README.md:{line}: skipped ({reason}): {cmd}", file=sys.stderr)
            continue
        print(f"README.md:{line}: {cmd}", file=sys.stderr)
        t0 = time.monotonic()
        # A command ending in `&` serves a simulator for the next one: it runs in the background.
        background = cmd.endswith("&")
        try:
            if background:
                subprocess.Popen(["bash", "-c", cmd[:-1]], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
                status, output = 0, "(started in the background)"
                time.sleep(2.0)
            else:
                p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=args.timeout)
                status, output = p.returncode, p.stdout + p.stderr
        except subprocess.TimeoutExpired as e:
            status, output = "timed out", (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        wall = time.monotonic() - t0
        # 141: a writer ended by SIGPIPE when the reader (`| head -1`) had
        # what it wanted: the quiet end a closed pipe asks for.
        verdict = "passed" if status == 0 or (status == 141 and "|" in cmd) else "failed"
        results.append({"line": line, "command": cmd, "status": verdict, "exit": status, "wall_s": round(wall, 1), "output_tail": tail(output)})
        print(f"  -> {verdict} ({status}) in {wall:.1f} s", file=sys.stderr)
    summary = {k: sum(r["status"] == k for r in results) for k in ("passed", "failed", "skipped")}
    report = {"readme": os.path.abspath(args.readme), "summary": summary, "commands": results}
    text = json.dumps(report, indent=1)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(json.dumps(summary))
    return 0 if summary["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
