"""The paper's reported numbers (ManiSkill3, its models), printed beside ours in the report tables."""

#: The paper's Table I (ManiSkill3, 100 scenes per task): method id -> task -> (GS, FGS, Steps).
PAPER_TABLE_I = {
    "fixed-view": ("AffordGrasp", {"mug-pour": (28, 27, 0), "knife-cut": (36, 21, 0), "scissors-cut": (29, 19, 0),
                                   "average": (31.0, 22.3, 0)}),
    "recon-nbv": ("Recon. NBV", {"mug-pour": (53, 53, 4.31), "knife-cut": (65, 59, 4.10),
                                 "scissors-cut": (55, 50, 3.19), "average": (57.7, 54.0, 3.87)}),
    "semantic-nbv": ("Semantic NBV", {"mug-pour": (34, 33, 0.49), "knife-cut": (73, 48, 0.37),
                                      "scissors-cut": (45, 39, 0.32), "average": (50.7, 40.0, 0.39)}),
    "atap-no-active": ("w/o Active Perception", {"mug-pour": (45, 42, 0), "knife-cut": (67, 56, 0),
                                                 "scissors-cut": (34, 27, 0), "average": (48.7, 41.7, 0)}),
    "atap-single-hyp": ("w/o Multi-hypothesis", {"mug-pour": (66, 63, 2.94), "knife-cut": (60, 56, 0.85),
                                                 "scissors-cut": (60, 60, 2.04), "average": (62.0, 59.7, 1.94)}),
    "atap": ("ATAP", {"mug-pour": (80, 68, 2.43), "knife-cut": (69, 65, 0.63), "scissors-cut": (69, 66, 1.90),
                      "average": (72.7, 66.3, 1.65)}),
}
#: The paper's Table II (85 high-occlusion scenes): method id -> (FGS %, Steps).
PAPER_TABLE_II = {"atap-single-hyp": (48.24, 3.14), "atap": (56.47, 2.51)}
