// `omniflow eval-traj`: an estimated trajectory against its ground truth (docs/cli.md).
#pragma once

#include <optional>
#include <string>

namespace omniflow::cli {

struct EvalTrajOptions {
  std::string estimate;
  std::string ground_truth;
  std::string align = "se3";  ///< se3, sim3 or none.
  double max_dt_s = 0.02;
  std::string plot;                 ///< PNG path, or empty.
  std::optional<double> max_ate_m;  ///< Exit 1 when the ATE RMSE exceeds it.
};

int eval_traj(const EvalTrajOptions& options);

}  // namespace omniflow::cli
