#!/usr/bin/env bash
# tests/env_checks.sh [--list | CHECK...]: host-side checks of run/env (a few seconds once the
# root exists). They must run on the host, not inside run/env (inside, run/env runs commands
# directly): .ci/run runs them before the suite; tests/test_env.py runs them when pytest itself
# runs on the host. Prints "ok NAME" / "FAIL NAME: ..." and "env checks: N passed, N failed".
# Exit 0 all passed, 1 a check failed, 77 skipped (inside run/env, a host where run/env runs
# natively, or not root).
#   tmp_checkout      a clone under /tmp: run/env works from it (the tmpfs on the root's /tmp
#                     used to hide the bind's mount point: "mount point does not exist")
#   outside_path      an absolute path outside the bound trees (--output /root/x) is refused
#                     with one line naming PPF_ENV_BIND, and nothing lands inside the root
#   relative_escape   the same for a relative path that leaves the bound trees (../../root/x)
#   bind              PPF_ENV_BIND makes a host directory under /tmp visible and writable
#   allowed           bound trees, /proc, the root's own system files still pass
set -uo pipefail
checkout=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
all=(tmp_checkout outside_path relative_escape bind allowed)
if [ "${1:-}" = --list ]; then printf '%s\n' "${all[@]}"; exit 0; fi
checks=("$@"); [ ${#checks[@]} -gt 0 ] || checks=("${all[@]}")

env_cmd=(bash "$checkout/run/env")
skip() { echo "env checks: skipped: $*"; echo "env checks: 0 passed, 0 failed, ${#checks[@]} skipped"; exit 77; }
[ -z "${PPF_ENV_INSIDE:-}" ] || skip "running inside run/env (the checks are of the host side)"
[ "$(id -u)" = 0 ] || skip "not root (run/env needs root to enter its Debian 13 root)"
# (the first call may build the root: its progress goes to stderr)
inside=$(cd "$checkout" && "${env_cmd[@]}" sh -c 'stat -c %d:%i /') \
    || { echo "FAIL run/env does not start (see above)"; echo "env checks: 0 passed, 1 failed"; exit 1; }
[ "$inside" != "$(stat -c %d:%i /)" ] || skip "run/env runs commands directly on this host (no root)"

work=$(mktemp -d /tmp/ppf-envcheck.XXXXXX)
trap 'rm -rf "$work"' EXIT
passed=0 failed=0
ok() { echo "ok $1"; passed=$((passed + 1)); }
fail() { echo "FAIL $1: $2"; failed=$((failed + 1)); }

refused() {   # NAME ARG...: run/env ARG... must exit 2 with one stderr line naming PPF_ENV_BIND
    local name=$1; shift
    local err rc
    err=$(cd "$checkout" && "${env_cmd[@]}" "$@" 2>&1 >/dev/null); rc=$?
    if [ $rc -ne 2 ]; then fail "$name" "run/env $* exited $rc (expected 2): $err"; return 1; fi
    if [ "$(printf '%s\n' "$err" | wc -l)" -ne 1 ] || [[ "$err" != *PPF_ENV_BIND=* ]]; then
        fail "$name" "expected one line naming PPF_ENV_BIND, got: $err"; return 1; fi
    return 0
}

absent_inside() {   # PATH: not inside the root (checked with the path check off)
    ! (cd "$checkout" && PPF_ENV_CHECK_PATHS=0 "${env_cmd[@]}" test -e "$1")
}

for c in "${checks[@]}"; do
    case "$c" in
    tmp_checkout)
        d="$work/clone"
        if ! git clone -q "$checkout" "$d" 2>/dev/null; then
            mkdir -p "$d" && cp -r "$checkout/run" "$checkout/docker" "$checkout/README.md" "$d/"
        fi
        cp "$checkout/run/env" "$d/run/env"; cp "$checkout/docker/packages.txt" "$d/docker/packages.txt"
        out=$(cd "$d" && run/env python3 -c 'import os; print(os.getcwd()); print(open("README.md").readline().strip())' 2>&1)
        rc=$?
        want="$d"$'\n'"$(head -1 "$d/README.md")"
        if [ $rc -eq 0 ] && [ "$out" = "$want" ]; then ok "$c"; else fail "$c" "exit $rc: $out"; fi;;
    outside_path)
        p="/root/ppf-envcheck-$$"
        if refused "$c" python3 -c 'import os, sys; os.makedirs(sys.argv[-1])' --output "$p" \
           && refused "$c" python3 -c 1 "--output=$p" \
           && refused "$c" python3 -c 1 "$work/elsewhere"; then
            if absent_inside "$p"; then ok "$c"; else fail "$c" "$p was created inside the root"; fi
        fi
        absent_inside "$p" || (cd "$checkout" && PPF_ENV_CHECK_PATHS=0 "${env_cmd[@]}" rmdir "$p");;
    relative_escape)
        rel=$(realpath -m --relative-to="$checkout" "/root/ppf-envcheck-$$")
        if refused "$c" python3 -c 1 "$rel"; then ok "$c"; fi;;
    bind)
        b="$work/bound"; mkdir -p "$b"
        if refused "$c" python3 -c 1 "$b/out"; then
            out=$(cd "$checkout" && PPF_ENV_BIND="$b" "${env_cmd[@]}" python3 -c \
                  'import sys; open(sys.argv[1] + "/f", "w").write("written inside")' "$b" 2>&1); rc=$?
            if [ $rc -eq 0 ] && [ "$(cat "$b/f" 2>/dev/null)" = "written inside" ]; then ok "$c"
            else fail "$c" "PPF_ENV_BIND=$b: exit $rc, $b/f: $(cat "$b/f" 2>&1) $out"; fi
        fi;;
    allowed)
        v=$(mktemp -d /var/tmp/ppf-envcheck.XXXXXX)
        out=$(cd "$checkout" && "${env_cmd[@]}" /usr/bin/env python3 -c \
              'import sys; open(sys.argv[1] + "/f", "w").write("x")' "$v" README.md run/test /proc/self /etc/passwd 2>&1)
        rc=$?
        if [ $rc -eq 0 ] && [ -f "$v/f" ]; then ok "$c"; else fail "$c" "exit $rc: $out"; fi
        rm -rf "$v";;
    *) fail "$c" "unknown check (known: ${all[*]})";;
    esac
done
echo "env checks: $passed passed, $failed failed"
[ $failed -eq 0 ]
