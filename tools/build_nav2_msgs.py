"""Build Nav2's NavigateToPose action (tools/nav2_msgs) into the running venv, pip-only.

``make venv`` runs it with the venv's Python after ``pip install -r requirements-nav2.txt``
(the rosidl generator wheels, the CMake packages they do not pull in, and the cmake wheel).
It configures, builds and installs the interface package into the venv's prefix, where
``from nav2_msgs.action import NavigateToPose`` then imports with no setup file sourced,
checks that import in a clean environment, and writes the stamp (``--stamp``) that make
caches the build behind.  Without a C/C++ compiler it prints one line saying so, writes
that line to ``<stamp>.skipped`` (the NavigateToPose tests skip with it as their reason)
and exits 0; any other failure is exit 1 with the end of the build log.
"""
import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
SOURCE = HERE / 'nav2_msgs'
#: Lines of the build log shown when a step fails.
LOG_TAIL_LINES = 30
#: The build should take at most this long (issue 19); a slower one is said, not failed.
TARGET_S = 60.0
#: Variables of a sourced ROS install or of the calling make that must not leak into the
#: build: it sees the venv's packages only, and runs its own parallel jobs.
DROPPED_ENV = ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH',
               'MAKEFLAGS', 'MFLAGS', 'MAKELEVEL')
#: The check run after the install, in an environment without PYTHONPATH or ROS variables.
IMPORT_CHECK = ('from nav2_msgs.action import NavigateToPose; '
                'g = NavigateToPose.Goal(behavior_tree="bt.xml"); '
                'assert NavigateToPose.Result().error_code == 0; '
                'assert NavigateToPose.Feedback().number_of_recoveries == 0')


class BuildError(Exception):
    """A step failed: the message names it and where its output is."""


def compilers(env: dict) -> tuple[str, str] | None:
    """(C, C++) compilers as CMake would pick them ($CC / $CXX, else cc / c++ and the
    usual names on PATH), or None when either is missing."""
    def find(var, names):
        if env.get(var):
            return shutil.which(env[var].split()[0], path=env.get('PATH'))
        return next(filter(None, (shutil.which(n, path=env.get('PATH')) for n in names)), None)
    cc = find('CC', ('cc', 'gcc', 'clang'))
    cxx = find('CXX', ('c++', 'g++', 'clang++'))
    return (cc, cxx) if cc and cxx else None


def build_env(prefix: Path) -> dict:
    """The environment the build runs in: the venv's tools first, nothing of a sourced ROS."""
    env = {k: v for k, v in os.environ.items() if k not in DROPPED_ENV}
    env['PATH'] = os.pathsep.join([str(prefix / 'bin'), env.get('PATH', os.defpath)])
    env['AMENT_PREFIX_PATH'] = str(prefix)
    env['CMAKE_PREFIX_PATH'] = str(prefix)
    return env


def run(step: str, cmd: list, env: dict, log) -> float:
    """Run one step, its output appended to ``log``; its wall time in s."""
    log.write(f'\n$ {" ".join(map(str, cmd))}\n')
    log.flush()
    start = time.monotonic()
    proc = subprocess.run([str(c) for c in cmd], env=env, stdout=log, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        raise BuildError(f'{step} failed (exit {proc.returncode})')
    return time.monotonic() - start


def build(prefix: Path, work: Path, log) -> dict:
    """Configure, build and install tools/nav2_msgs into ``prefix``; the steps' times."""
    env = build_env(prefix)
    cmake = shutil.which('cmake', path=env['PATH'])
    if cmake is None:
        raise BuildError('cmake not found: pip install -r requirements-nav2.txt installs it')
    generator = ['-G', 'Ninja'] if shutil.which('ninja', path=env['PATH']) else []
    shutil.rmtree(work, ignore_errors=True)
    times = {'configure': run('configure', [
        cmake, '-S', SOURCE, '-B', work, *generator, f'-DCMAKE_INSTALL_PREFIX={prefix}',
        f'-DCMAKE_PREFIX_PATH={prefix}', f'-DPython3_EXECUTABLE={sys.executable}',
        '-DBUILD_TESTING=OFF'], env, log)}
    times['build'] = run('build', [cmake, '--build', work, '-j', str(os.cpu_count() or 1)],
                         env, log)
    times['install'] = run('install', [cmake, '--install', work], env, log)
    times['import check'] = run('import check', [sys.executable, '-c', IMPORT_CHECK],
                                {k: v for k, v in env.items() if k != 'AMENT_PREFIX_PATH'}, log)
    return times


def tail(path: Path) -> str:
    """The last LOG_TAIL_LINES lines of a log."""
    lines = path.read_text(errors='replace').splitlines()
    return '\n'.join(lines[-LOG_TAIL_LINES:])


def main(argv=None) -> int:
    """Build, or say in one line why not; the exit code (0 built or skipped, 1 failed)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--stamp', type=Path, required=True,
                        help='written on success (make caches the build behind it)')
    args = parser.parse_args(argv)
    prefix = Path(sys.prefix)
    skipped = args.stamp.with_name(args.stamp.name + '.skipped')
    args.stamp.unlink(missing_ok=True)
    if compilers(os.environ) is None:
        line = ('nav2_msgs not built: no C/C++ compiler (cc and c++, or $CC and $CXX) on PATH; '
                'the NavigateToPose tests skip (install gcc and g++, then make venv)')
        print(line)
        skipped.write_text(line + '\n')
        return 0
    work = prefix / 'build' / 'nav2_msgs'
    log_path = prefix / 'build' / 'nav2_msgs.log'
    log_path.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    try:
        with open(log_path, 'w', encoding='utf-8') as log:
            times = build(prefix, work, log)
    except BuildError as exc:
        print(f'nav2_msgs: {exc}; the end of {log_path}:\n{tail(log_path)}', file=sys.stderr)
        return 1
    total = time.monotonic() - start
    shutil.rmtree(work, ignore_errors=True)
    steps = ', '.join(f'{name} {t:.1f} s' for name, t in times.items())
    line = (f'nav2_msgs (NavigateToPose, navigation2 jazzy) built into {prefix} in '
            f'{total:.1f} s ({steps})')
    if total > TARGET_S:
        line += f'; slower than the {TARGET_S:.0f} s target'
    print(line)
    skipped.unlink(missing_ok=True)
    args.stamp.write_text(line + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
