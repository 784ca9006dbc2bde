# Conda environment of every rule, for `snakemake --use-conda` users. It mirrors the
# dependencies of pyproject.toml; keep the two in step.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - numpy>=2.0
  - scipy>=1.13
  - pandas>=2.2
  - pyarrow>=16
  - rasterio>=1.4
  - matplotlib-base>=3.8
  - scikit-learn=1.9
  - pytorch=2.13=*cpu*
  - pinocchio>=3.0
  - mlflow>=3.0
  - jsonschema>=4.20
  - pyyaml>=6
  - snakemake-minimal>=9,<10
  - pip
  - pip:
      - warp-lang>=1.12,<2
      # the gspknn package itself (pip runs in this file's folder)
      - -e ..
