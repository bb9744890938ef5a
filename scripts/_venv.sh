# Shared by scripts/check and scripts/demo: create .venv and install the project with an extra.
# torch (only the test oracle needs it) is pinned to the CPU build that lies on these machines; a bare
# `torch` would pull a multi-GB CUDA build. MAVProxy, the real ground station of the SITL tests, is
# installed without its GUI dependencies, as its own docs suggest for a headless machine.
ensure_venv() {
    local extra="$1"
    if [ ! -x .venv/bin/python ]; then
        python3 -m venv .venv
    fi
    local pip=(.venv/bin/python -m pip install --quiet --disable-pip-version-check)
    if [ "$extra" = "dev" ]; then
        "${pip[@]}" "torch==2.13.0" -e ".[dev]"
        "${pip[@]}" --no-deps "mavproxy==1.8.75" "pyserial>=3.5"
    else
        "${pip[@]}" -e ".[${extra}]"
    fi
}
