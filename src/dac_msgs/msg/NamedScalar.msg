# A named scalar statistic, e.g. name "critic_loss", value 0.12.
string name
float64 value
