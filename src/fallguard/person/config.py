"""Parameters of the person stage (which objects are tried, when a pose is a person, postures)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PersonConfig:
    """Thresholds of `fallguard.person.find_people` and its candidate selection.

    Attributes
    ----------
    min_box_score : float
        A detector's person box with at least this score is a candidate.
    min_length_m, max_length_m : float
        A depth object is a candidate for a person on the floor when its longer side along
        the floor is in this range (a lying adult or child, not a sock or a sofa) ...
    min_width_m, max_width_m : float
        ... its shorter side along the floor is in this range (a body, not a cable; a
        lying adult with the arms out or the knees drawn up, not a rug or a bed) ...
    max_elongation : float
        ... it is at most this many times longer than wide (a lying adult is 3 to 6 times
        longer than wide on the floor; longer and thinner is a pole, a board or a cable) ...
    min_top_height_m, max_top_height_m : float
        ... and its top is in this range above the floor: a body on the floor is at least
        a lying child's chest thick (flat things, papers and rugs, are not bodies) and low
        (lying; a sitting or standing person is found from the detector's box).
    require_top_in_view : bool
        Depth objects cut by the image's top edge are not candidates (their top is
        unknown). Off: a body lying 3 m ahead runs off the top of a robot's view, and the
        pose model tells it from furniture cut there (`fallguard eval real`: no person on
        the real frames), within ``max_pose_runs_per_frame``.
    merge_gap_m : float
        Low depth objects whose footprints on the floor (nearest points) are at most this
        far apart are joined into one candidate (a body cut into pieces by the depth
        segmentation), nearest pairs first, while the joined footprint stays within
        ``max_length_m`` x ``max_width_m`` (a body's size: unrelated low things side by
        side do not chain into one candidate).
    max_no_depth_gap_m, min_no_depth_share : float
        Farther apart, up to ``max_no_depth_gap_m`` (a thigh's length), they are joined
        when at least ``min_no_depth_share`` of the image between their nearest points has
        no depth: dark clothes the sensor returns none for (simulated trousers leave a
        0.35-0.45 m gap between the torso and the shins); visible floor between two
        things keeps them apart.
    body_length_m, body_width_m : float
        A typical adult lying on the floor: candidates are tried in the order of how far
        (in log size) their footprint is from it, the detector's person boxes first.
    max_pose_runs_per_frame : int
        At most this many pose model runs (one per rotated crop) per frame, on the most
        body-like candidates first: each run costs about one pose forward pass
        (``fallguard bench person``). A lying body needs at most four: it and its largest
        piece, two rotations each (``fallguard eval hazards --people`` finds as many
        with four as with more).
    crop_margin : float
        The crop around a candidate is widened by this fraction of its size on each side,
        so that hands and feet at the edge stay in view of the pose model.
    round_top_share : float
        A depth candidate whose top half (the 50th to the 90th percentile of its points'
        heights above the floor) spans at least this share of its width is round across,
        a body, and its crops are resampled square-on to the camera; flatter ones parallel
        to the floor (`fallguard.person.find`). Simulated lying bodies: 0.08 (along the
        view, where both are alike) to 0.31; real photos pasted on a low box: at most 0.04.
    max_top_share : float
        A depth candidate whose top half (that same span of heights) spans more than
        this share of its width rises like a face standing up (a box's side, a panel, a
        chair's back: the real things of pcl_floor and nyu_living, 0.63 to 0.89) rather
        than lying like a body seen from above (simulated lying bodies and their pieces
        0.10 to 0.50, photos on a low box at most 0.04, models/README.md): it is not tried.
    min_crop_length_m, min_crop_width_m : float
        The top-down crop of a depth candidate covers at least this much of the floor along
        and across its long axis, so that a body whose dark clothes gave no depth on one
        part (only the torso segmented, say) is still whole in the crop; at most twice the
        candidate's own size.
    min_person_score : float
        Mean keypoint confidence of the best rotation from which a candidate is a person.
        On the real photos of tools/measure_pose_models.py, upright people score 0.37 to
        0.58 and things at most 0.19 at the rotations a lying body allows (models/README.md).
    early_accept_score : float
        A rotation scoring this much is kept without trying the others: upside-down
        people scored at most 0.30 on the measured photos, so only a body the right way up
        reaches it.
    pair_rotations : bool
        The two rotations of an elongated candidate (its long axis upright, the head one
        way or the other: the 3D shape does not tell which, models/README.md) are shown to
        the pose model side by side in one crop, one run instead of two; the
        single-person model puts its person on the copy that looks more like one, and its
        mean keypoint confidence is the pair's score. Off: one run per rotation.
    pair_min_score : float
        A pair scoring less is neither way a person and is not run again; a pair scoring
        from this up to ``min_person_score`` is run again on its chosen rotation alone
        (the copy beside it lowers the score of some bodies). In models/README.md the
        real things score at most 0.16 in a pair; the body pieces whose better rotation
        alone reaches ``min_person_score`` at least 0.17, but for two (0.13, 0.15) of
        bodies found whole.
    pair_rerun_min_keypoints : int
        An unsure pair is run again alone only with at least this many keypoints of
        ``min_keypoint_score`` or more: a body that its copy beside it scores low still
        has most of its keypoints located with confidence, a thing in the unsure band
        scores there from a few weak head keypoints. In models/README.md the lying bodies
        whose rotation alone reaches ``min_person_score`` have 8 to 12 such keypoints in
        the pair; the things scoring in the unsure band that way 3 and 4 (the others,
        with 10 to 15, score at most 0.23 alone).
    min_keypoint_score : float
        Keypoints below this confidence are not placed in 3D nor used for the posture.
    depth_window_px : int
        A keypoint's depth is the median of the valid depth within this many pixels of it
        (inside the candidate's mask when it has one).
    min_depth_keypoints : int
        With fewer torso keypoints (head, shoulders, hips) on valid depth, the keypoints are
        placed from the floor ray instead, flagged less certain.
    lying_max_height_m : float
        Lying: head, shoulders and hips all at most this high above the floor.
    sitting_max_hip_height_m : float
        Sitting on the floor: hips at most this high, head above ``lying_max_height_m``.
    sitting_max_shoulder_height_m : float
        Without hips placed (hidden by the knees, or out of the crop): sitting on the floor
        when the shoulders are at most this high, above ``lying_max_height_m``. An adult's
        shoulders are about 0.55-0.65 m above the seat, so 0.5-0.7 m sitting on the floor,
        1 m or more on a chair and 1.2 m or more standing.
    memory_max_score : float
        In a sequence (`fallguard.naming.cleared`), a depth candidate whose best pose
        score is under this is remembered as "no person here" and not tried again while
        it stays the same thing, until the name cache's re-check (``[naming]
        track_recheck_frames``). Below the lowest score of a body piece or a body found
        whole in a pair (0.13, models/README.md); 0: nothing is remembered.
    """

    min_box_score: float = 0.3
    min_length_m: float = 0.7
    max_length_m: float = 2.3
    min_width_m: float = 0.15
    max_width_m: float = 1.0
    max_elongation: float = 7.0
    min_top_height_m: float = 0.1
    max_top_height_m: float = 0.7
    require_top_in_view: bool = False
    merge_gap_m: float = 0.15
    max_no_depth_gap_m: float = 0.6
    min_no_depth_share: float = 0.5
    body_length_m: float = 1.7
    body_width_m: float = 0.4
    max_pose_runs_per_frame: int = 4
    crop_margin: float = 0.1
    round_top_share: float = 0.1
    max_top_share: float = 0.56
    min_crop_length_m: float = 2.0
    min_crop_width_m: float = 0.8
    min_person_score: float = 0.3
    early_accept_score: float = 0.4
    pair_rotations: bool = True
    pair_min_score: float = 0.15
    pair_rerun_min_keypoints: int = 6
    min_keypoint_score: float = 0.2
    depth_window_px: int = 3
    min_depth_keypoints: int = 3
    lying_max_height_m: float = 0.5
    sitting_max_hip_height_m: float = 0.35
    sitting_max_shoulder_height_m: float = 0.8
    memory_max_score: float = 0.12
