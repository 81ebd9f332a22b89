"""The paper's analysis reproduced (paper) and the task workspace study (workspace)."""
