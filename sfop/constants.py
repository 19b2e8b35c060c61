"""Every tuned constant of sfop, each with the reason it has its value.

"FAUST_r" below is the 190-pair benchmark of ``benchmarks/accuracy.py`` (see
docs/benchmarks.md). These values were chosen on FAUST_r and checked on TOSCA_r;
on other meshings they are a starting point, not a law. The settings of the
initial map that a schedule may override (its ``init`` block) are in
:class:`sfop.init.InitSettings`; ``presets/default.json`` states them in full.
"""

# --- spectrum and descriptors -------------------------------------------------------
DEFAULT_K = 200  # eigenpairs per shape: the default schedule refines up to size 200
SLICE_VERTICES = 2000  # above this many vertices the eigenpairs are computed in slices; one BLAS
#                       thread, as a prepare worker has: 80K 40 -> 26 s, 20K 6.6 -> 4.2 s, 5K (FAUST_r,
#                       TOSCA_r) 1.55-1.65 -> 0.87-0.94 s, 3K 1.07 -> 0.74 s, 2K 0.66 -> 0.54 s (with two
#                       threads 5K 1.27 -> 0.97 s); at 500 vertices k = 200 slices leave gaps
SLICE_PAIRS = 65  # eigenpairs per slice: 3 slices for k = 200 (block Lanczos, one thread: 80K 24.7 s
#                 against 27.3 with 50 and 31.8 with 90; 20K 4.3 s against 7.1 with 50)
SLICE_OVERLAP = 10  # each slice asks for this many more, so that consecutive slices overlap
BLOCK_SIZE = 8  # vectors per block of the slices' block Lanczos (an 80K slice: 4 -> 6.7 s, 8 -> 5.3 s,
#                16 -> 7.7 s; more vectors per solve, but a lower Krylov degree for the same count)
BLOCK_BASIS = 8  # the block Lanczos gives a slice up (to ARPACK) at this many vectors per eigenpair
#                 (80K slices converge at 4-4.5)
BLOCK_TOL = 1e-10  # converged: Lanczos residual ||T x - mu x||_A below this times |mu|
N_ENERGIES = 100  # WKS energies (the usual choice of the WKS and pyFM codes)

# --- mesh repair ----------------------------------------------------------------------
COMPONENT_KEEP = 0.1  # match on the components with at least this share of the largest one's
#                       area; marching-cubes crumbs (FAUST_remeshed/mc) are below 0.03% of it

NEGATIVE_WEIGHTS_NOTE = 0.05  # sfop check notes a mesh with more negative cotangent weights than
#                              this: FAUST_r 0.04-0.17%, FAUST_remeshed iso/mc/dense 1-3.6%,
#                              qes and TOSCA_r 15-19%

# --- sampled refinement -------------------------------------------------------------
SAMPLE_THRESHOLD = 10000  # above this many vertices refine on samples: a 20K pair took 25 s dense
#                           (error 1.07) and 2.8 s on 5,000 samples (1.05), scale benchmark
DEFAULT_SAMPLES = 5000  # samples per shape then (10,000 samples: 1.07 in 7.6 s, no better)
CONTEST_SAMPLES = 2000  # the contest ranks its hypotheses refined on this many samples per shape
#                        (a spacing of ~0.022 sqrt(area): five samples per wavelength of the 200th
#                        eigenfunction); FAUST_r 190 pairs: 161 maps the same as the contest at full
#                        resolution, mean 1.89 against 1.87, 6.04 s per pair against 8.63
PROBE_SAMPLES = 1000  # samples for the brief refinement that ranks each candidate initial map

# --- initial map: the quadratic energy's default weights (see sfop.fmap) ------------
DEFAULT_WEIGHTS = {
    # relative to the descriptor term; each term is normalised by its mean Hessian diagonal
    "descriptor": 1.0,
    "laplacian": 1e-2,  # a light Laplacian-commutativity prior (pyFM's default order)
    "commutativity": 1e-1,  # descriptor commutativity, as in pyFM's default
    "orientation": 1.0,  # the orientation term of Ren et al. 2018 (its sign is chosen per candidate)
}
# the brief ZoomOut that ranks the candidate initial maps (on PROBE_SAMPLES samples)
PROBE_SCHEDULE = {
    "name": "probe",
    "stages": [{"family": "zoomout", "sizes": {"start": 20, "stop": 100, "step": 10}}],
}

# --- self-symmetry and partial flips (sfop.symmetry) ---------------------------------
# orientation-reversing candidates for a shape's own symmetry: smaller sizes than for a
# pair find the mirror of 18 of the 20 FAUST_r shapes (the pair candidates: 15)
SYMMETRY_CANDIDATES = tuple((k, -o) for k in (6, 10, 15, 20, 30) for o in (1.0, 3.0))
FIELD_K = 30  # eigenfunctions of a that low-pass the orientation field (a part, not a triangle)
FLIP_SHARE = 0.03  # a mirrored part above this share of a's area is looked at (FAUST_r)
FLIP_KEEP = 0.5  # a correction must leave at most this fraction of the mirrored share
FLIP_CLEAN = 0.2  # a correction leaving under FLIP_CLEAN * FLIP_SHARE needs no second side
FLIP_DIRICHLET = 0.95  # and must lower the Dirichlet ratio (sfop.score) by this factor: it
#                        removes a seam. FAUST_r, all trials recorded (benchmarks/contest.py): the
#                        17 real corrections 0.60-0.82 and one 0.94; in place (no seam) 0.99-1.01;
#                        harmful 1.05-1.74
FLIP_COVERAGE = 0.05  # and must not leave more of b uncovered (every trial recorded: +-0.05)
FLIP_PROBE_STOP = 1.2  # refined first on PROBE_SAMPLES samples, a candidate stops there when its
#                        ratio rises above this x the input's: a third of the FAUST_r trials (harmful
#                        ones reach 1.74); samples overestimate by up to 0.3, so no tighter
FLIP_ROUNDS = 2  # corrections in a row at most (a second mirrored part may be left)

# --- map scores without ground truth (sfop.score) -------------------------------------
DIRICHLET_K = 100  # eigenfunctions that low-pass the pulled-back coordinates: shapes at the
#                    scale of a hand, far above any mesh's edge length
COVERAGE_K = 30  # eigenfunctions that measure where the map carries a's area on b
DESCRIPTOR_BAND = 0.3  # the highest 30% of the WKS energies: the local features that tell a
#                        body's front from its back (the lowest energies see whole limbs)
DESCRIPTOR_MARGIN = 0.25  # a rival alike in score is no doubt when its descriptor residual is above
#                          (1 + this) x the winner's: FAUST_r, 4 pairs, the right map against its
#                          front/back turn (alike in score) 1.36-2.3x
TURNED_DESCRIPTOR = 1.0  # the turned probe is a doubt only when its residual is below this x the
#                          winner's (it keeps the local features better): alike in score, a right
#                          winner's probe keeps them 0.57-1.25x as well, a wrong one's 0.75-1.04x
#                          (FAUST_remeshed mixed, mixedend, front_ends collections; docs/method.md).
#                          1 + DESCRIPTOR_MARGIN instead, with the probe judged at every vertex,
#                          marked 11 of mixed's 47 right maps (3 with this) and 12 of FAUST_r's 187

TURNED_STOP = 3.0  # and the probe stops after the schedule's first stage when its residual there (on
#                    the contest's samples) is at least this x the winner's: 168 pairs of 7 sets
#                    (FAUST_r, TOSCA_r, FAUST_remeshed within), every probe that ended below 1x
#                    was at most 2.2x then; 54% of the probes stop (a fifth of a pair's time)

# --- hypothesis contest (sfop.pipeline) ---------------------------------------------
# directions "auto": also match b -> a when a -> b's best map is flipped or above either:
SUSPECT_DIRICHLET = 1.2  # FAUST_r 190 pairs: right maps 1.00-1.12 (an isometry: 1), torn 1.3-1.6
SUSPECT_COVERAGE = 0.3  # right maps 0.02-0.15 (0 for an area-preserving map); onto half of b ~0.9
# the best-scored candidate of a -> b (init.scored) stays in the contest only when its map is
SCORED_DIRICHLET = 1.05  # near-isometric: TOSCA_r maps it fixed 1.009-1.023; FAUST_r 082, 085 -> 094
#                          a torn basin at 1.13-1.14 (error 41) that would stop the search for the right map
# part recombination (sfop.recombine): the winner with another map on some of the parts of a
# where the two are apart, searched only when the winner's map looks torn
RECOMBINE_DIRICHLET = 1.1  # above this Dirichlet ratio (right maps: FAUST_r 190 p90 1.08, max 1.11;
#                            TOSCA_r david13 -> david6, legs swapped, 1.18): the search costs ~1.6 s
RECOMBINE_SHARE = 0.02  # parts of at least this share of a's area (a hand is ~1-2% of a body)
RECOMBINE_PARTS = 4  # the largest this many parts: every non-empty subset of them is scored
RECOMBINE_CUTS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)  # a turned map's parts: a's halves
#   across its longest axis at these area quantiles (a tenth apart: a part turned is a whole
#   limb or half a body, and a composite costs a score, ~3 ms at 5,000 vertices)
REPLACE_LANDMARKS = 16  # torn parts placed again from their distances to this many samples of the rest
#   (8-32 give one map on FAUST_remeshed mc 092 -> dense 089; each costs a Dijkstra, ~10 ms at 15K)
# a match is reported unsure when another orientation-preserving hypothesis scores within
# UNSURE_MARGIN of the winner and differs from it: more than UNSURE_APART (sqrt-area units,
# an error of 10 in the published tables' x100 unit) apart on more than UNSURE_SHARE of a
UNSURE_MARGIN = 0.02  # also the margin inside which the image-edge stretch breaks ties (FAUST_r:
#                       0.01-0.05 pick the same maps; without it, one orientation-preserving
#                       front/back swap, error 54, wins by 0.003)
UNSURE_APART = 0.1
UNSURE_SHARE = 0.2
SAME_SHARE = 0.01  # two contest candidates apart (UNSURE_APART) on at most this share of a after the
#                    schedule's first stage are one map: only the first goes on (FAUST_r: the pairs
#                    that merge are apart on <= 0.1% then, and 0% at the end)

# --- part or whole (sfop.partial) ----------------------------------------------------
PART_BOUNDARY = 0.5  # a surface whose boundary is longer than this x sqrt(its area) is a part: the
#                      rim of a hole of 2% of the area (2 sqrt(pi 0.02) = 0.50). Whole shapes here:
#                      0 but TOSCA_r victoria10 (0.18, one small hole); cut, holed and one-view parts
#                      of them (benchmarks/partial.py) 1.2-5.2

# --- point clouds (sfop.cloud) ------------------------------------------------------
CLOUD_NORMALS = 10  # neighbours whose spread gives a normal where the file has none
CLOUD_NEIGHBOURS = 30  # neighbours whose local Delaunay triangles build the Laplacian (as
#                        robust-laplacian's point_cloud_laplacian: about three rings)
CLOUD_SHEET_FACING = 0.0  # a neighbour whose normal faces away (cosine <= 0) is on another sheet
CLOUD_SHEET_ELEVATION = 0.5  # and so is one more than 30 degrees off the tangent plane (a smooth
#                              sheet within three rings stays well inside; a touching part does not)
CLOUD_OUTLIER = 1.5  # a point more than 1.5 spacings above its neighbours' tangent planes (median)
#                      is off the surface. FAUST_remeshed clouds: 0-1 points of 10,000 pass it (a
#                      fingertip); of 2% strays, 30-45%. At 1.0: 3-9 points and 45-50% (docs/meshes.md)
CLOUD_FAN = 8  # neighbours joined into the tangent fan around each point (about one ring
#                and a half of a uniform sampling, so that every direction is covered)

# --- a collection checks itself (sfop.collection, sfop batch --consistent) ---------
CONSISTENCY_SAMPLES = 300  # samples per shape where two maps of it are compared (a spacing of
#                            ~0.06 sqrt(area): parts the size of a hand; the compared share is 20%)
CONSISTENCY_SHARE = 0.5  # two maps of x carried onto each other disagree when apart (UNSURE_APART) on
#                         more than this share of x's samples: FAUST_remeshed/mixed, 11 shapes, right
#                         maps composed: at most 0.33; a wrong map against right ones: median 0.56-0.94
CONSISTENCY_QUANTILE = 0.9  # a shape's largest cluster of maps is doubted when its median score is
#                            above this quantile of the collection's other maps: a statistic of the
#                            collection itself, not a constant of one data set

# --- landmarks (sfop.landmarks) ------------------------------------------------------
LANDMARK_WEIGHT = 1.0  # the landmark distances together weigh as much as the WKS descriptors
LANDMARK_SEARCH = 3.0  # and in the refinement's point-map search, 3 times the spectral embedding
#                        (both as A-norms: k for the first k eigenfunctions); chosen on TOSCA_r
#                        nonIsometric with 3 and 5 landmarks among 1, 3 and 10 (docs/method.md)

# --- fitted schedules (sfop.fit, sfop fit) -------------------------------------------
FIT_ORDER = 20  # Jacobi degree of a fitted bank: the Meyer bank of 6 filters is then fitted to
#                 0.028 (root mean square on [0, lam_max]; degree 8, the jacobi preset's: 0.094; 12: 0.061)
FIT_ROWS = 300  # ground-truth points per pair (a seeded random choice) where the fit measures a map:
#                 19 FAUST_r maps, the mean over them 5% above the mean over all 5,000 points, single
#                 pairs 1-33% off; designs are compared on the same points. 300 rows of distances
#                 hold 1.2 kB per target vertex (6 MB for a 5,000-vertex target)
FIT_SAMPLES = CONTEST_SAMPLES  # the fit's search refines on the contest's samples, as the contest does
FIT_TOLERANCE = 0.005  # a design replaces the best so far when it lowers the objective by 0.5%: on
#                        50 FAUST_r pairs a design 0.8% better on samples was 0.6% worse at every vertex
FIT_ROUNDS = 8  # rounds of the coordinate search at most (each tries every neighbour of the best)
FIT_COST = 1.1  # a design costs at most 1.1 times the base's nominal nearest-neighbour work
#                 (the sum of its steps' sizes): a fitted schedule runs within 10% of its base
FIT_SIGNIFICANCE = 0.05  # fitted on landmarks, a design whose maps cover the targets less evenly
#                          than the base's on more pairs than a fair coin explains at this level is
#                          refused (a one-sided sign test: a convention, not a constant of one set)

# --- sparse starts (sfop.sparse, sfop.starts.sparse) --------------------------------
EXTREMITY_RADIUS = 0.15  # a tip is the highest average geodesic distance within this (sqrt-area units:
#                          a hand or a foot of a body of unit area, a finger far below it)
EXTREMITY_PROMINENCE = 0.5  # and stands above the lowest within it by half the radius: walking the
#                             radius from a tip towards the rest brings it that much nearer to most
#                             of the surface; on a flat AGD (a sphere) no vertex does
EXTREMITY_SOURCES = 32  # farthest-point sources of the average geodesic distance (a Dijkstra each)
EXTREMITY_MAX = 8  # tips per shape at most, the highest first (a body's five, an animal's tail and ears)
SPARSE_DIRICHLET = 2.0  # sparse starts where the best descriptor map's Dirichlet ratio is above this: torn
#                        everywhere (TOSCA_r gorilla -> man 4-7), not at a limb (FAUST_r torn 1.3-1.6, mended
#                        by the composites; asked for there, they moved FAUST_r 080 -> 097 2.88 -> 53.6)
SPARSE_MIN = 3  # fewer tips on either shape: no sparse start (three fix a map up to its symmetries)
SPARSE_SETS = 8  # consistent assignments kept at most: the 2 x 2 x 2 left/right swaps of a body's
#                  hands, feet and head tie on geodesic distances; the ranking decides
SPARSE_TIE = 0.1  # an assignment is kept within (1 + this) x the best's distortion
SPARSE_FLOOR = 0.01  # plus this: an isometric copy's symmetric twins differ by mesh noise
REANCHOR_POINTS = 5  # a sparse map is refined again keeping this many farthest-point samples of a on
#                     their images (the 5 spread landmarks that fix a body's map in the landmark benchmark)
