#!/usr/bin/env bash
# One fcm-run solve as a Slurm batch job.
#
#   sbatch [sbatch options] jobs/slurm/fcm.sbatch SCENE.toml OUT.h5 [PETSc options...]
#
# Ranks, nodes and time are ordinary sbatch options, given on the command line (they override
# the defaults below), e.g. 64 ranks on 2 nodes for 2 hours:
#
#   sbatch --nodes=2 --ntasks-per-node=32 --time=02:00:00 \
#          jobs/slurm/fcm.sbatch jobs/scenes/normal.toml runs/normal.h5 -snes_monitor -log_view
#
# Everything after OUT.h5 goes to fcm-run: PETSc options, and --strict (refuse options no
# PETSc object of the solve reads, instead of warning: for campaigns).
# Environment knobs (export them, or sbatch --export=ALL,NAME=value):
#   FCM_LAUNCHER  srun (default: PMI launch, binding and accounting by Slurm) or mpirun
#   FCM_SRUN_ARGS extra srun flags, e.g. "--mpi=pmix" or "--mpi=pmi2" (site-specific)
#   FCM_PYTHON    the Python that has fcm_petsc, petsc4py, mpi4py and a parallel h5py
#                 (default: python3 on PATH; load your site's PETSc / MPI modules first,
#                 e.g. in FCM_SETUP)
#   FCM_SETUP     a shell snippet run before the solve ("module load petsc py-h5py", "source
#                 ~/venvs/fcm/bin/activate", ...)
#   FCM_OVERWRITE set to 1 to replace an existing OUT.h5 (default: fcm-run refuses, exit 2)
#   FCM_NTASKS    ranks when run outside Slurm (default 2; under Slurm: SLURM_NTASKS)
# Exit status: fcm-run's (docs/exit-codes.md): 0 converged and physical; 2 bad scene, option or
# usage, or too large for the job (nothing written); 3 unphysical (a negative or non-finite
# density: file kept with physical = false); 4 not converged; 5 output error; 6 PETSc error.
# So a dependent job (--dependency=afterok:ID) runs only after a physical, converged solve.
#
# Memory: about 5.6 KiB per lattice node in total over all ranks (BYTES_PER_NODE in
# fcm_petsc/scene/cost.py; 6 unknowns per node); fcm-run refuses a scene that will not fit in
# the memory of the nodes it runs on.  PETSc is memory-bandwidth bound: choose ranks per node
# by measurement (PETSc's `make streams`), often fewer than the cores.  More in
# docs/cluster.md.
#
#SBATCH --job-name=fcm
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=8
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=fcm-%j.out
set -euo pipefail

if [[ $# -lt 2 ]]; then
    echo "usage: sbatch [sbatch options] $0 SCENE.toml OUT.h5 [PETSc options...]" >&2
    exit 2
fi
scene=$1
out=$2
shift 2

# One thread per MPI rank: PETSc ranks must not also spawn OpenMP / BLAS threads.
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
# Parallel HDF5 on NFS / Lustre / GPFS: "unable to lock file" errors are cured by this
# (h5py#1082).  Harmless on local disks.
export HDF5_USE_FILE_LOCKING=FALSE

if [[ -n "${FCM_SETUP:-}" ]]; then
    eval "$FCM_SETUP"
fi
python=${FCM_PYTHON:-python3}
ntasks=${SLURM_NTASKS:-${FCM_NTASKS:-2}}
launcher=${FCM_LAUNCHER:-srun}
overwrite=()
[[ "${FCM_OVERWRITE:-0}" == 1 ]] && overwrite=(--overwrite)
mkdir -p "$(dirname "$out")"

echo "fcm.sbatch: job ${SLURM_JOB_ID:-local} on ${SLURM_JOB_NUM_NODES:-1} node(s), $ntasks ranks," \
     "launcher $launcher, started $(date -Is)"
echo "fcm.sbatch: $scene -> $out; PETSc options: ${*:-none}"
# Not `python -m mpi4py`: it would turn fcm-run's exit statuses 3-5 into an MPI_Abort at exit
# (and lose them); fcm-run itself already calls MPI_Abort on an unexpected error on one rank, so
# a failing rank ends the job instead of deadlocking the allocation.
cmd=("$python" -m fcm_petsc.app.cli "$scene" -o "$out" "${overwrite[@]}" "$@")
status=0
case "$launcher" in
    srun)
        # shellcheck disable=SC2086  # FCM_SRUN_ARGS is a list of words
        srun --ntasks="$ntasks" --cpu-bind=cores ${FCM_SRUN_ARGS:-} "${cmd[@]}" || status=$?
        ;;
    mpirun)
        mpirun -n "$ntasks" --bind-to core "${cmd[@]}" || status=$?
        ;;
    *)
        echo "fcm.sbatch: FCM_LAUNCHER must be srun or mpirun, not '$launcher'" >&2
        exit 2
        ;;
esac
echo "fcm.sbatch: fcm-run exit status $status, finished $(date -Is)"
exit "$status"
