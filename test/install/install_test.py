#!/usr/bin/python3
"""The installed package on its own: installs the built workspace into a temporary folder
(DESTDIR=... cmake --install, as a binary package is made: catkin installs its setup files to the
configured prefix itself), then with the source and build trees and the configured install prefix
out of reach (hidden under empty mounts where the kernel allows it; the environment is the one the
installed setup.bash gives on its own)
runs simulate -> process -> evaluate on a short simulated clip, checks evaluate's figures,
resolves and runs track.launch, and looks for the source and build paths in every installed file.

  install_test.py --build-dir B --install-prefix P --forbid PATH... --hide PATH... --results FILE.xml [--keep]

Writes one JUnit test case per check to FILE.xml; exits 0 when they all pass."""
import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import traceback
import xml.etree.ElementTree as ET

SIM_FRAMES = 90  # 3 s at the rig's 29.97 frames/s: start-up, auto-initialisation and tracking
# Bounds on evaluate's figures for that clip: well outside what the tracker does (a tenth of a
# millimetre RMS, every marker output) and well inside what a broken install would give.
TRACKED_RMS_MAX_M = 1.0e-3
OUTPUT_FRACTION_MIN = 0.9
LIVE_TIMEOUT_S = 60.0


class CheckFailed(Exception):
    pass


class Results:
    def __init__(self):
        self.cases = []  # (name, seconds, failure text or None, skipped text or None)

    def run(self, name, check):
        start = time.monotonic()
        failure = skipped = None
        try:
            note = check()
            if isinstance(note, Skip):
                skipped = note.reason
        except CheckFailed as err:
            failure = str(err)
        except Exception:  # a crash of the check is a failure too, with its traceback
            failure = traceback.format_exc()
        seconds = time.monotonic() - start
        self.cases.append((name, seconds, failure, skipped))
        verdict = "FAILED" if failure else ("skipped" if skipped else "ok")
        print(f"[install test] {name}: {verdict} ({seconds:.1f} s)" + (f"\n{failure}" if failure else ""), flush=True)
        return failure is None

    def skip(self, name, reason):
        self.cases.append((name, 0.0, None, reason))
        print(f"[install test] {name}: skipped ({reason})", flush=True)

    def write(self, path):
        suite = ET.Element("testsuite", name="mirror_mocap_install", tests=str(len(self.cases)),
                           failures=str(sum(1 for c in self.cases if c[2])),
                           skipped=str(sum(1 for c in self.cases if c[3])), errors="0")
        for name, seconds, failure, skipped in self.cases:
            case = ET.SubElement(suite, "testcase", classname="InstallSpace", name=name, time=f"{seconds:.3f}")
            if failure:
                ET.SubElement(case, "failure", message=failure.splitlines()[0][:200] if failure else "").text = failure
            elif skipped:
                ET.SubElement(case, "skipped", message=skipped)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        ET.ElementTree(suite).write(path, encoding="utf-8", xml_declaration=True)


class Skip:
    def __init__(self, reason):
        self.reason = reason


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tail(text, lines=25):
    return "\n".join((text or "").splitlines()[-lines:])


class InstallTest:
    def __init__(self, args):
        self.args = args
        self.root = tempfile.mkdtemp(prefix="mirror_mocap_install_test.")
        for hidden in args.hide + [args.install_prefix]:
            if os.path.realpath(self.root).startswith(os.path.realpath(hidden) + os.sep):
                shutil.rmtree(self.root)
                self.root = tempfile.mkdtemp(prefix="mirror_mocap_install_test.", dir="/tmp")
        self.destdir = os.path.join(self.root, "destdir")
        # Where the files land: the configured prefix under DESTDIR.
        self.prefix = os.path.normpath(self.destdir + os.sep + os.path.abspath(args.install_prefix))
        # The configured prefix itself may hold an earlier install: hidden too when it lies in the
        # workspace (catkin_make's install/ beside build/), never a system folder.
        build_parent = os.path.dirname(os.path.realpath(args.build_dir))
        self.hide = list(args.hide)
        if os.path.dirname(os.path.realpath(args.install_prefix)) == build_parent:
            self.hide.append(args.install_prefix)
        self.work = os.path.join(self.root, "work")
        os.makedirs(self.work)
        self.master_port = free_port()
        self.env = None  # after the install: installed_environment()
        self.hiding = self.can_hide()

    def installed_environment(self):
        """The environment the installed prefix's local_setup.bash gives, sourced from a clean one
        (the system's ROS only): this prefix alone, without the underlays catkin chains in
        setup.bash (the workspaces on CMAKE_PREFIX_PATH when the build was configured)."""
        keep = ("HOME", "USER", "LOGNAME", "LANG", "LC_ALL", "TERM", "TZ")
        clean = {k: v for k, v in os.environ.items() if k in keep}
        clean["PATH"] = "/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin"
        setup = os.path.join(self.prefix, "local_setup.bash")
        proc = subprocess.run(["bash", "-c", 'source "$1" && env -0', "bash", setup], env=clean, cwd=self.work,
                              capture_output=True, timeout=60)
        if proc.returncode != 0:
            raise CheckFailed(f"source {setup} failed:\n{tail(proc.stderr.decode(errors='replace'))}")
        env = dict(item.split("=", 1) for item in proc.stdout.decode().split("\0") if "=" in item)
        for name in ("PWD", "OLDPWD", "SHLVL", "_"):
            env.pop(name, None)
        env.update({
            "ROS_HOME": os.path.join(self.root, "ros_home"),
            "ROS_LOG_DIR": os.path.join(self.root, "ros_home", "log"),
            "ROS_MASTER_URI": f"http://127.0.0.1:{self.master_port}",
            "ROS_HOSTNAME": "127.0.0.1",
            "ROSCONSOLE_STDOUT_LINE_BUFFERED": "1",
        })
        named = sorted(f"{k}={v}" for k, v in env.items() if any(p in v for p in self.args.forbid))
        if named:
            raise CheckFailed("the installed local_setup.bash names build paths: " + "; ".join(named))
        return env

    def can_hide(self):
        """Whether empty tmpfs mounts can hide the source and build trees from the programs (a
        private mount namespace: root, or user namespaces allowed)."""
        if not shutil.which("unshare"):
            return False
        probe = subprocess.run(self.hidden_command(["true"], hide=[self.work]), capture_output=True, text=True, timeout=60)
        return probe.returncode == 0

    def hidden_folders(self):
        """The folders to cover: real paths, none inside another (a mount over the outer one
        takes the inner one's mount point away)."""
        folders = sorted({os.path.realpath(h) for h in self.hide if os.path.isdir(h)})
        return [f for f in folders if not any(f.startswith(o + os.sep) for o in folders)]

    def hidden_command(self, command, hide=None):
        hide = self.hidden_folders() if hide is None else hide
        mounts = " && ".join(f"mount -t tmpfs -o ro,size=4k tmpfs '{h}'" for h in hide if os.path.isdir(h))
        script = (mounts + " && " if mounts else "") + 'exec "$@"'
        unshare = ["unshare", "--mount", "--propagation", "private"]
        if os.geteuid() != 0:
            unshare.insert(1, "--map-root-user")
        return unshare + ["sh", "-c", script, "sh"] + command

    def command(self, command):
        return self.hidden_command(command) if self.hiding else command

    def run(self, command, timeout, **kwargs):
        return subprocess.run(self.command(command), env=self.env, cwd=self.work, capture_output=True,
                              text=True, timeout=timeout, **kwargs)

    def run_ok(self, what, command, timeout=120):
        proc = self.run(command, timeout)
        if proc.returncode != 0:
            raise CheckFailed(f"{what} exited with {proc.returncode}:\n{tail(proc.stdout)}\n{tail(proc.stderr)}")
        return proc

    # ---- checks ----------------------------------------------------------------------------
    def install(self):
        proc = subprocess.run(["cmake", "--install", self.args.build_dir], env=dict(os.environ, DESTDIR=self.destdir),
                              capture_output=True, text=True, timeout=300)
        if proc.returncode != 0:
            raise CheckFailed(f"cmake --install exited with {proc.returncode}:\n{tail(proc.stdout)}\n{tail(proc.stderr)}")
        share = os.path.join(self.prefix, "share", "mirror_mocap")
        expected = ["setup.bash", "local_setup.bash", ".catkin", "lib/mirror_mocap/simulate", "lib/mirror_mocap/process", "lib/mirror_mocap/evaluate",
                    "lib/libmirror_mocap_sim.so", "lib/libmirror_mocap_nodelets.so",
                    "share/mirror_mocap/package.xml", "share/mirror_mocap/nodelet_plugins.xml",
                    "share/mirror_mocap/LICENSE", "share/mirror_mocap/launch/track.launch",
                    "share/mirror_mocap/config/rig.yaml", "share/mirror_mocap/data/face/landmarks.yaml",
                    "share/mirror_mocap/rviz/mirror_mocap.rviz"]
        missing = [p for p in expected if not os.path.exists(os.path.join(self.prefix, p))]
        if missing:
            raise CheckFailed("not installed: " + ", ".join(missing))
        self.env = self.installed_environment()
        for name, wanted in (("ROS_PACKAGE_PATH", os.path.join(self.prefix, "share")),
                             ("LD_LIBRARY_PATH", os.path.join(self.prefix, "lib")),
                             ("CMAKE_PREFIX_PATH", self.prefix)):
            if wanted not in self.env.get(name, "").split(os.pathsep):
                raise CheckFailed(f"local_setup.bash gives {name}={self.env.get(name, '')}, without {wanted}")
        links = [os.path.join(d, n) for d, ds, fs in os.walk(share) for n in ds + fs if os.path.islink(os.path.join(d, n))]
        if links:
            raise CheckFailed("symbolic links installed (they point into the build or source tree): " + ", ".join(links))

    def underlays_without_own_devel(self, data):
        """catkin's _setup_util.py lists, as the install space's underlays, the workspaces that were on
        CMAKE_PREFIX_PATH when the build was configured: this workspace's own devel space whenever
        catkin_make ran in a shell that had sourced it (catkin_make run_tests after sourcing
        devel/setup.bash does). That is how the workspace was configured, not a file of this
        package, and the test runs on local_setup.bash, which chains no underlays: dropped from the
        list (and named in the output) before the scan."""
        devel = os.path.normpath(self.args.devel_prefix)

        def drop(match):
            entries = match.group(2).decode().split(";")
            kept = [e for e in entries if os.path.normpath(e) != devel]
            if len(kept) != len(entries):
                print(f"[install test] note: _setup_util.py lists {devel} as an underlay (the build was configured "
                      "with it on CMAKE_PREFIX_PATH; scripts/setup configures without it)")
            return match.group(1) + ";".join(kept).encode() + match.group(3)

        return re.sub(rb"(CMAKE_PREFIX_PATH = r')([^']+)(')", drop, data)

    def no_build_paths(self):
        """No installed file names the source tree, the build tree or the devel space."""
        needles = sorted({os.path.normpath(p).encode() for p in self.args.forbid}, key=len, reverse=True)
        hits = []
        for folder, _, files in os.walk(self.destdir):
            for name in files:
                path = os.path.join(folder, name)
                if os.path.islink(path):
                    target = os.readlink(path).encode()
                    found = [n for n in needles if n in target]
                else:
                    with open(path, "rb") as f:
                        data = f.read()
                    if name == "_setup_util.py":
                        data = self.underlays_without_own_devel(data)
                    found = [n for n in needles if n in data]
                if found:
                    hits.append(f"{os.path.relpath(path, self.destdir)}: {found[0].decode()}")
        if hits:
            raise CheckFailed(f"{len(hits)} installed files name a build path:\n" + "\n".join(hits[:40]))

    def hidden(self):
        if not self.hiding:
            return Skip("no private mount namespace here (unshare --mount refused): the programs ran with "
                        "the source and build trees in place, with an environment that names neither")
        probe = self.run(["sh", "-c", 'for d in "$@"; do [ -z "$(ls -A "$d")" ] || { echo "$d"; exit 1; }; done', "sh"]
                         + self.hide, 30)
        if probe.returncode != 0:
            raise CheckFailed(f"still visible to the programs: {probe.stdout.strip()} {probe.stderr.strip()}")
        return None

    def simulate(self):
        self.run_ok("simulate", ["rosrun", "mirror_mocap", "simulate", "--out", "clip.bag",
                                 "--frames", str(SIM_FRAMES), "--seed", "1"])
        for f in ("clip.bag", "clip.layout.yaml"):
            if not os.path.isfile(os.path.join(self.work, f)):
                raise CheckFailed(f"simulate wrote no {f}")

    def process(self):
        # The rig, colour classes and (beside the clip) layout come from the defaults: the
        # installed config/.
        self.run_ok("process", ["rosrun", "mirror_mocap", "process", "clip.bag", "--out", "result.bag",
                                "--csv", "markers.csv", "--no-progress"])
        for f in ("result.bag", "markers.csv"):
            if not os.path.isfile(os.path.join(self.work, f)):
                raise CheckFailed(f"process wrote no {f}")

    def evaluate(self):
        proc = self.run_ok("evaluate", ["rosrun", "mirror_mocap", "evaluate", "--truth", "clip.bag",
                                        "--result", "result.bag", "--json", "evaluation.json"])
        with open(os.path.join(self.work, "evaluation.json")) as f:
            ev = json.load(f)
        problems = []
        tracked = ev["error_head_frame"]["tracked"]
        if not ev["matched_frames"] == ev["truth_frames"] == SIM_FRAMES:
            problems.append(f"frames: truth {ev['truth_frames']}, matched {ev['matched_frames']}, expected {SIM_FRAMES}")
        if not tracked["count"] > 0 or not tracked["rms_m"] < TRACKED_RMS_MAX_M:
            problems.append(f"tracked RMS {tracked['rms_m']} m over {tracked['count']} samples (bound {TRACKED_RMS_MAX_M} m)")
        if not ev["output_fraction"] >= OUTPUT_FRACTION_MIN:
            problems.append(f"output fraction {ev['output_fraction']} (bound {OUTPUT_FRACTION_MIN})")
        if problems:
            raise CheckFailed("; ".join(problems) + "\n" + tail(proc.stdout))
        summary = [line for line in proc.stdout.splitlines() if "tracked" in line and "head frame" in line]
        print("[install test] evaluate: " + (summary[0].strip() if summary else f"tracked RMS {tracked['rms_m']} m"))

    def launch_resolves(self):
        proc = self.run_ok("roslaunch --nodes", ["roslaunch", "--nodes", "mirror_mocap", "track.launch"], 60)
        nodes = set(proc.stdout.split())
        wanted = {"/mirror_mocap_manager", "/simulated_rig", "/extraction", "/triangulation", "/head_pose", "/tracking"}
        if not wanted <= nodes:
            raise CheckFailed(f"track.launch nodes {sorted(nodes)} lack {sorted(wanted - nodes)}")
        proc = self.run_ok("roslaunch --files", ["roslaunch", "--files", "mirror_mocap", "track.launch"], 60)
        launch = os.path.join(self.prefix, "share", "mirror_mocap", "launch", "track.launch")
        if os.path.realpath(proc.stdout.split()[0]) != os.path.realpath(launch):
            raise CheckFailed(f"track.launch resolved to {proc.stdout.strip()}, not {launch}")
        proc = self.run_ok("roslaunch --dump-params", ["roslaunch", "--dump-params", "mirror_mocap", "track.launch"], 60)
        rig = re.search(r"/extraction/rig_file:\s*(\S+)", proc.stdout)
        if not rig or not rig.group(1).startswith(os.path.join(self.prefix, "share", "mirror_mocap", "config")):
            raise CheckFailed("track.launch's rig file is not the installed one:\n" + tail(proc.stdout))

    def launch_runs(self):
        """track.launch on the simulated rig: the nodelets load from the installed plugin
        description, read the installed config and data, and publish tracked markers."""
        launch = subprocess.Popen(self.command(["roslaunch", "-p", str(self.master_port), "mirror_mocap", "track.launch"]),
                                  env=self.env, cwd=self.work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, start_new_session=True)
        try:
            deadline = time.monotonic() + LIVE_TIMEOUT_S
            best = 0
            while time.monotonic() < deadline and launch.poll() is None:
                try:
                    proc = self.run(["rostopic", "echo", "-n", "10", "--noarr", "/markers/num_tracked"],
                                    timeout=max(1.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    break
                values = [int(v) for v in re.findall(r"^(\d+)\s*$", proc.stdout, re.M)]
                best = max([best] + values)
                if best > 0:
                    nodes = set(self.run(["rosnode", "list"], 30).stdout.split())
                    wanted = {"/mirror_mocap_manager", "/rig_visualization", "/world_to_camera"}
                    if not wanted <= nodes:
                        raise CheckFailed(f"running nodes {sorted(nodes)} lack {sorted(wanted - nodes)}")
                    return None
                time.sleep(0.5)
            raise CheckFailed(f"no tracked markers on /markers within {LIVE_TIMEOUT_S:.0f} s (best {best}); launch "
                              f"{'exited ' + str(launch.returncode) if launch.poll() is not None else 'running'}")
        finally:
            if launch.poll() is None:
                os.killpg(launch.pid, 2)  # SIGINT: roslaunch shuts its nodes and master down
                try:
                    launch.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(launch.pid, 9)
                    launch.wait()
            output = launch.stdout.read() if launch.stdout else ""
            if "[ERROR]" in output or "exception" in output.lower():
                print("[install test] track.launch output:\n" + tail(output, 40))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", required=True, help="the workspace's build folder (cmake --install runs on it)")
    parser.add_argument("--install-prefix", required=True, help="the configured CMAKE_INSTALL_PREFIX")
    parser.add_argument("--devel-prefix", required=True, help="the workspace's devel space (CATKIN_DEVEL_PREFIX)")
    parser.add_argument("--forbid", nargs="+", required=True, help="paths no installed file may contain")
    parser.add_argument("--hide", nargs="+", required=True, help="folders hidden from the installed programs")
    parser.add_argument("--results", required=True, help="JUnit XML file to write")
    parser.add_argument("--keep", action="store_true", help="keep the temporary prefix (its path is printed)")
    args = parser.parse_args()

    test = InstallTest(args)
    results = Results()
    print(f"[install test] prefix {test.prefix}; source and build trees "
          f"{'hidden' if test.hiding else 'not hidden (no private mount namespace)'}", flush=True)
    try:
        if results.run("install", test.install):
            results.run("no_build_paths_in_installed_files", test.no_build_paths)
            results.run("source_and_build_trees_hidden", test.hidden)
            if results.run("simulate", test.simulate) and results.run("process", test.process):
                results.run("evaluate", test.evaluate)
            else:
                results.skip("evaluate", "no clip or result to evaluate")
            results.run("track_launch_resolves", test.launch_resolves)
            results.run("track_launch_runs", test.launch_runs)
    finally:
        results.write(args.results)
        if args.keep:
            print(f"[install test] kept {test.root}")
        else:
            shutil.rmtree(test.root, ignore_errors=True)
    return 1 if any(c[2] for c in results.cases) else 0


if __name__ == "__main__":
    sys.exit(main())
