"""Serial post-processing of fcm-petsc output files (numpy, h5py, matplotlib; no PETSc, no MPI).

Response functions on horizontal planes and on planes normal to a tilted load, their shape (peak,
widths, skewness, transmitted force), the number, positions and separation of their peaks, width
against depth beside Flamant's elastic solution, the force balance of every row, depth views
(planes in one domain, the base of layers, domain-size sensitivity) and superposition.
Conventions (``docs/model.md``): lengths in units of the mean free path λ, x to the right, z = depth
(down), compression positive, responses = stress − background.
"""
from .comparisons import (DomainSizeChange, SuperpositionCheck, WidthSeries, domain_size_change,
                          layer_bases, superposition, width_series)
from .elastic import FLAMANT_WIDTH_FACTOR, elastic_normal_stress, flamant_stress
from .force_balance import ForceBalance, force_balance
from .output_file import Load, OutputFile, OutputFileError, read_output
from .peaks import PROMINENCE_FRACTION, Peaks, PlanePeaks, find_peaks, plane_peaks, profile_peaks
from .planes import (SAMPLES_PER_SPACING, Profile, force_plane_response, horizontal_response,
                     lattice_interpolate, normal_stress_response)
from .profile_shape import SKEW_WINDOW_FRACTION, LineFit, ProfileStats, fit_line, profile_stats

__all__ = [
    "DomainSizeChange", "FLAMANT_WIDTH_FACTOR", "ForceBalance", "LineFit", "Load", "OutputFile",
    "OutputFileError", "PROMINENCE_FRACTION", "Peaks", "PlanePeaks", "Profile", "ProfileStats",
    "SAMPLES_PER_SPACING", "SKEW_WINDOW_FRACTION", "SuperpositionCheck", "WidthSeries",
    "domain_size_change", "elastic_normal_stress", "find_peaks", "fit_line", "flamant_stress",
    "force_balance", "force_plane_response", "horizontal_response", "lattice_interpolate",
    "layer_bases", "normal_stress_response", "plane_peaks", "profile_peaks", "profile_stats",
    "read_output", "superposition", "width_series",
]
