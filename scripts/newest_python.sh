#!/usr/bin/env sh
# Print the newest Python 3.13 / 3.12 interpreter that runs here (pyenv's versions first, then
# PATH; a pyenv shim for a version not selected fails to run and is skipped). `make test-newest`
# builds its venv with it. Exit 1, printing nothing, when there is none.
for v in 3.13 3.12; do
  for c in $(ls -d "$HOME"/.pyenv/versions/"$v".*/bin/python"$v" 2>/dev/null | sort -V -r) \
           $(command -v "python$v" 2>/dev/null); do
    if "$c" -c "import sys; sys.exit(sys.version_info[:2] != ($(echo $v | tr . ,)))" \
        >/dev/null 2>&1; then
      echo "$c"
      exit 0
    fi
  done
done
exit 1
