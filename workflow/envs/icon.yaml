# Software of every rule: the `icon` package of this checkout with its pinned
# dependencies (pyproject.toml). Used only with `--software-deployment-method conda`;
# the usual set-up is the project's virtual environment (see README.md). torch must be
# the CPU build 2.13.0, installed before the rest.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - --editable ../..
