# The live tissue estimate of the tissue bank (no tissue state given): the leading hypothesis
# of the bank and how sure the bank is of it (docs/models.md, "The tissue bank").

# stamp = the wrench sample's stamp
std_msgs/Header header

# The leading hypothesis in words (with the parameters that declare it in a parameter file).
string hypothesis

# Its tissue stiffness k_t [N/m]: inf for the rigid tissue, NaN for the papers' velocity-driven
# model (which has no tissue body).
float64 stiffness

# Its tissue damping c_t [N s/m] (inf / NaN as stiffness).
float64 damping

# Its tissue engagement: "contact", "whole", "rigid" or "papers".
string engagement

# Its posterior weight [-].
float64 weight

# The evidence's samples, decayed by the memory time (tissue_memory) [-].
float64 effective_samples

# The learnt noise of the interaction force [N].
float64 noise

# How many hypotheses the bank holds.
uint32 hypotheses
