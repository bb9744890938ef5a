# Shared by scripts/check and scripts/demo: create .venv and install the project with an extra.
# torch is pinned to the CPU build that lies on these machines; a bare `torch` would pull a CUDA build.
ensure_venv() {
    local extra="$1"
    if [ ! -x .venv/bin/python ]; then
        python3 -m venv .venv
    fi
    .venv/bin/python -m pip install --quiet --disable-pip-version-check "torch==2.13.0" -e ".[${extra}]"
}
