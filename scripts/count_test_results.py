#!/usr/bin/python3
"""Sum the JUnit XML files catkin wrote and print 'N skipped (reasons)', then, last,
'N passed, N failed' (exit 1 on any failure).

A test binary that crashed leaves catkin's MISSING-*.xml with a failure, so it counts too. The
reasons of the skipped tests are their <skipped message="..."> (gtest's GTEST_SKIP() text, after
the file:line gtest puts first), each with its count."""
import collections
import glob
import os
import re
import sys
import xml.etree.ElementTree as ET


def skip_reason(case):
    """What a skipped test case said it was missing (gtest: 'file:line\\nmessage')."""
    skipped = case.find("skipped")
    if skipped is None:
        return "not run"
    message = (skipped.get("message") or skipped.text or "").strip()
    lines = message.split("\n", 1)
    if len(lines) == 2 and re.fullmatch(r".+:\d+", lines[0].strip()):
        message = lines[1].strip()
    return message or "no reason given"


def main():
    folder = sys.argv[1]
    files = sorted(glob.glob(os.path.join(folder, "**", "*.xml"), recursive=True))
    passed = failed = 0
    skipped = collections.Counter()
    for path in files:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as err:
            print(f"unreadable result file {path}: {err}")
            failed += 1
            continue
        suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
        for suite in suites:
            for case in suite.iter("testcase"):
                if case.find("failure") is not None or case.find("error") is not None:
                    failed += 1
                    print(f"FAILED: {suite.get('name')}.{case.get('name')} ({os.path.basename(path)})")
                elif case.find("skipped") is not None or case.get("status") == "notrun":
                    skipped[skip_reason(case)] += 1
                else:
                    passed += 1
    if not files:
        print("no test result files found in", folder)
        failed += 1
    total_skipped = sum(skipped.values())
    if len(skipped) == 1:
        reasons = f" ({next(iter(skipped))})"
    elif skipped:
        reasons = " (" + "; ".join(f"{n}: {reason}" for reason, n in skipped.most_common()) + ")"
    else:
        reasons = ""
    print(f"{total_skipped} skipped{reasons}")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
