#!/usr/bin/env bash
# Creates (or brings up to date) .venv-imitation: the imitation library (1.0.1) with the versions
# it pins, in a virtual environment of its own, apart from the project's .venv and requirements/.
#     bash benchmarks/imitation/setup.sh            # PYTHON=python3.11 by default; about 1.8 GB
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
venv="$root/.venv-imitation"
python="${PYTHON:-python3.11}"
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
  echo "setup.sh: needs Python 3.11 (the version requirements.txt was resolved for); set PYTHON" >&2
  exit 1
fi
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
printf '*\n' > "$venv/.gitignore"   # git leaves the environment alone
"$venv/bin/pip" install --quiet -r "$root/benchmarks/imitation/requirements.txt"
"$venv/bin/python" - <<'PY'
import gymnasium, imitation, stable_baselines3
env = gymnasium.make("Hopper-v4")
env.reset(seed=0)
print(f"imitation {imitation.__version__}, stable-baselines3 {stable_baselines3.__version__}, "
      f"gymnasium {gymnasium.__version__}: ready")
PY
