#!/usr/bin/env python3
"""Exit 0 when every test that failed in a `ctest --output-on-failure` log failed only by
LeakSanitizer's own tracer crash at exit (google/sanitizers#1353): its output holds "Tracer caught
signal" and "LeakSanitizer has encountered a fatal error" and no sanitizer report.
Exit 1 otherwise, or when the log names no failed test (scripts/sanitize.sh).

    only_tracer_crashes.py CTEST_LOG
"""
import re
import sys

REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer: detected", "runtime error:")


def failed_blocks(lines):
    """The output block of each failed test: from its result line to the next test's line."""
    blocks, current = {}, None
    for line in lines:
        m = re.match(r"\s*\d+/\d+ Test\s+#\d+: (\S+) .*\*\*\*(Failed|Exception)", line)
        if m:
            current = m.group(1)
            blocks[current] = []
            continue
        if re.match(r"\s*(Start\s+\d+:|\d+/\d+ Test\s+#)", line) or line.startswith(("The following tests FAILED", "Total Test time")):
            current = None
        if current:
            blocks[current].append(line)
    return blocks


def main():
    with open(sys.argv[1], errors="replace") as f:
        blocks = failed_blocks(f.read().splitlines())
    if not blocks:
        return 1
    ok = True
    for name, block in blocks.items():
        text = "\n".join(block)
        # The crash aborts the process (the test's own, or a `mastsim` it ran, whose exit 134 then
        # fails an assertion): what matters is that no sanitizer reported anything. The failed
        # tests are run again, and must pass then.
        tracer = "Tracer caught signal" in text and "LeakSanitizer has encountered a fatal error" in text
        report = any(r in text for r in REPORTS)
        print(f"{name}: {'tracer crash at exit' if tracer and not report else 'a real failure'}")
        ok = ok and tracer and not report
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
