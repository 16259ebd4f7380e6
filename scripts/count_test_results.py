#!/usr/bin/python3
"""Sum the JUnit XML files catkin wrote and print 'N passed, N failed' (exit 1 on any failure).

A test binary that crashed leaves catkin's MISSING-*.xml with a failure, so it counts too."""
import glob
import os
import sys
import xml.etree.ElementTree as ET


def main():
    folder = sys.argv[1]
    files = sorted(glob.glob(os.path.join(folder, "**", "*.xml"), recursive=True))
    passed = failed = skipped = 0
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
                    skipped += 1
                else:
                    passed += 1
    if not files:
        print("no test result files found in", folder)
        failed += 1
    line = f"{passed} passed, {failed} failed"
    if skipped:
        line += f", {skipped} skipped"
    print(line)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
