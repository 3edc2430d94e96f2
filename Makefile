# Two commands on a fresh machine of this project's kind (Debian 12, root):
#   make run    installs what is missing, then solves jobs/scenes/normal.toml on 2 ranks
#   make test   installs what is missing, then runs the whole test suite (MPI tests on 2 ranks)
# A second call skips what is already there.  On a cluster, see README.md ("On a cluster").

SYSTEM_PYTHON ?= /usr/bin/python3
VENV          ?= .venv
PY            := $(VENV)/bin/python
NP            ?= 2
DEBIAN_PACKAGES := python3-petsc4py python3-mpi4py python3-h5py-mpi python3-numpy \
                   python3-matplotlib python3-scipy python3-pytest python3-hypothesis \
                   python3-venv openmpi-bin
# Open MPI refuses root without these; CI runs as root.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export OMP_NUM_THREADS := 1
MPIRUN ?= mpirun -n $(NP)

.PHONY: run test setup system paper depth-study double-peak clean
run: setup
	@mkdir -p runs
	$(MPIRUN) $(VENV)/bin/fcm-run jobs/scenes/normal.toml -o runs/normal.h5 --overwrite

# The paper's response-function experiments on 2 ranks, figures into docs/figures (minutes).
paper: setup
	$(PY) jobs/paper --np $(NP) --figures docs/figures

# The depth-scaling study at laptop sizes (see jobs/depth_study --help for a cluster).
depth-study: setup
	$(PY) jobs/depth_study --np $(NP)

# Socolar's double peak: peaks of the response against depth on families A and B, figures into
# docs/figures, table in runs/double_peak (see docs/double-peak.md; jobs/double_peak --quick).
double-peak: setup
	$(PY) jobs/double_peak --np $(NP) --figures docs/figures

test: setup $(VENV)/.test-tools
	$(PY) -m pytest -q tests

setup: $(VENV)/.installed

system: $(VENV)/.system

# The PETSc/MPI/HDF5 stack from Debian's packages (docs/install.md): seconds, no build.
$(VENV)/.system:
	@if ! dpkg -s $(DEBIAN_PACKAGES) >/dev/null 2>&1; then \
	  echo "installing the Debian PETSc/MPI/HDF5 stack"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(DEBIAN_PACKAGES) >/dev/null; \
	fi
	@test -d $(VENV) || $(SYSTEM_PYTHON) -m venv --system-site-packages $(VENV)
	@# Debian's petsc4py is found through PETSC_DIR; point the venv at it once, here.
	@dir=$$(ls -d /usr/lib/petscdir/petsc*/*-real/lib/python3/dist-packages 2>/dev/null | tail -n 1); \
	  test -n "$$dir" || { echo "no Debian petsc4py found under /usr/lib/petscdir"; exit 1; }; \
	  site=$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'); \
	  echo "$$dir" > "$$site/debian-petsc4py.pth"
	@touch $@

# The project itself, editable, resolving nothing from PyPI (that would shadow Debian's
# parallel h5py and numpy 1.24 ABI).
$(VENV)/.installed: $(VENV)/.system pyproject.toml
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	$(PY) -c 'import petsc4py, mpi4py, h5py, numpy; petsc4py.init([]); from petsc4py import PETSc; print("PETSc", PETSc.Sys.getVersion(), "h5py", h5py.version.version)'
	@touch $@

# VTK's XDMF reader (the one ParaView uses) checks the .xmf sidecars in the tests.
$(VENV)/.test-tools: $(VENV)/.installed
	$(PY) -m pip install -q --no-deps "vtk>=9.2"
	@touch $@

clean:
	rm -rf runs
