#!/usr/bin/env bash
# Runs one command-line test's script (vkpose_cli_test in tests/CMakeLists.txt), given as $1. With errexit and
# pipefail, `vkpose ... | tee f && grep ...` fails when vkpose fails, which sh -c did not see. An expected
# failure is `exits_with 1 vkpose ... 2> err && grep -q 'message' err`: it checks the status itself, so a run
# that fails for a validation error (status 3, see `vkpose --help`) instead of its arguments fails the test.
# Each command is traced to the original stderr, so the last one traced is the one that failed.
set -eo pipefail
exec 3>&2

exits_with() {
  local - want=$1 got=0
  set +x
  shift
  "$@" || got=$?
  if [ "$got" -ne "$want" ]; then
    echo "exit status $got, expected $want: $*" >&3
    return 1
  fi
}

BASH_XTRACEFD=3
set -x
eval "$1"
