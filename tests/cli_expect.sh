#!/bin/sh
# Runs a command and checks its exit status and that its output (stdout and stderr) matches
# an extended regular expression: cli_expect.sh STATUS REGEX COMMAND [ARG...]
want=$1 pattern=$2
shift 2
out=$("$@" 2>&1)
rc=$?
printf '%s\n' "$out" | tail -n 20
if [ "$rc" -ne "$want" ]; then
  echo "cli_expect: exit status $rc, expected $want: $*"
  exit 1
fi
if ! printf '%s\n' "$out" | grep -Eq -- "$pattern"; then
  echo "cli_expect: output does not match '$pattern': $*"
  exit 1
fi
