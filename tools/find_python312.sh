#!/bin/sh
# Print the path of a working CPython 3.12 interpreter, or explain what is missing and exit 1.
#
# ROS 2 Jazzy's PyPI wheels exist for CPython 3.12 only, so the project's virtual environment
# must be built with exactly that version. Candidates, first that works wins:
#   1. $PYTHON, if set (with a warning when it is not a working 3.12);
#   2. python3.12 on PATH (a pyenv shim may exist yet fail when 3.12 is not selected, so each
#      candidate is run and its version checked, not just looked up);
#   3. $(pyenv root)/versions/3.12.*/bin/python3.12, newest first;
#   4. ~/.pyenv/versions/3.12.*/bin/python3.12, newest first;
#   5. /usr/bin/python3.12, /usr/local/bin/python3.12.
# Usage: tools/find_python312.sh [-v]   (-v: report each candidate tried on stderr)

verbose=0
[ "${1:-}" = "-v" ] && verbose=1

log() {
    [ "$verbose" -eq 1 ] && printf '%s\n' "$*" >&2
    return 0
}

# Succeeds when "$1" runs and is CPython 3.12 with a working venv module.
is_python312() {
    [ -n "$1" ] || return 1
    "$1" -c 'import sys, venv; sys.exit(0 if sys.version_info[:2] == (3, 12) else 1)' \
        >/dev/null 2>&1
}

try() {
    if is_python312 "$1"; then
        log "find_python312: using $1"
        printf '%s\n' "$1"
        exit 0
    fi
    log "find_python312: not a working Python 3.12: $1"
}

# The 3.12.* installs under a versions directory, newest numbered release first.
try_versions_dir() {
    [ -d "$1" ] || return 0
    best=''
    best_patch=-1
    for dir in "$1"/3.12.*; do
        [ -d "$dir" ] || continue
        patch=${dir##*/3.12.}
        case "$patch" in
            ''|*[!0-9]*) continue ;;
        esac
        if [ "$patch" -gt "$best_patch" ] && is_python312 "$dir/bin/python3.12"; then
            best=$dir
            best_patch=$patch
        fi
    done
    [ -n "$best" ] && try "$best/bin/python3.12"
    for dir in "$1"/3.12.*; do
        [ -d "$dir" ] && try "$dir/bin/python3.12"
    done
    return 0
}

if [ -n "${PYTHON:-}" ]; then
    if is_python312 "$PYTHON"; then
        printf '%s\n' "$PYTHON"
        exit 0
    fi
    echo "warning: PYTHON=$PYTHON is not a working CPython 3.12; searching elsewhere." >&2
fi

if command -v python3.12 >/dev/null 2>&1; then
    try "$(command -v python3.12)"
fi

if command -v pyenv >/dev/null 2>&1; then
    pyenv_root=$(pyenv root 2>/dev/null)
    [ -n "$pyenv_root" ] && try_versions_dir "$pyenv_root/versions"
fi
[ -n "${PYENV_ROOT:-}" ] && try_versions_dir "$PYENV_ROOT/versions"
[ -n "${HOME:-}" ] && try_versions_dir "$HOME/.pyenv/versions"

try /usr/bin/python3.12
try /usr/local/bin/python3.12

cat >&2 <<'EOF'
error: no working CPython 3.12 interpreter found.
ROS 2 Jazzy is installed from PyPI wheels that exist for CPython 3.12 only.
Looked for: $PYTHON, python3.12 on PATH, $(pyenv root) and $PYENV_ROOT versions/3.12.*,
~/.pyenv/versions/3.12.*/bin/python3.12, /usr/bin/python3.12, /usr/local/bin/python3.12.
Get one of these, for example:
  pyenv install 3.12                     (with pyenv; no need to select it)
  apt-get install python3.12 python3.12-venv   (Debian/Ubuntu releases that ship 3.12)
or point PYTHON at an existing interpreter: make venv PYTHON=/path/to/python3.12
EOF
exit 1
