// Times RVO2's RVOSimulator::doStep on CrowdNav's circle crossing (time step 0.25 s,
// neighbor_dist 10, max_neighbors 10, time_horizon 5, time_horizon_obst 5, radius 0.3,
// v_pref 1), the same agents as our `crowd_step/orca_*` benchmark. Built by rvo2_reference.sh.
#include <RVO.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

int main(int argc, char** argv) {
  const int n = argc > 1 ? std::atoi(argv[1]) : 6;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 2000;
  const double radius = 4.0;
  RVO::RVOSimulator sim;
  sim.setTimeStep(0.25f);
  sim.setAgentDefaults(10.0f, 10, 5.0f, 5.0f, 0.3f, 1.0f);
  std::vector<RVO::Vector2> starts, goals;
  for (int i = 0; i < n; ++i) {
    const double th = i * 2 * M_PI / n + 0.01 * i;  // a little asymmetry, as CrowdNav's noise
    starts.emplace_back(radius * std::cos(th), radius * std::sin(th));
    goals.push_back(-starts.back());
    sim.addAgent(starts.back());
  }
  long steps = 0;
  double micros = 0;
  for (int rep = 0; rep < reps; ++rep) {
    for (int i = 0; i < n; ++i) {
      sim.setAgentPosition(i, starts[i]);
      sim.setAgentVelocity(i, RVO::Vector2(0, 0));
    }
    for (int k = 0; k < 40; ++k) {
      for (int i = 0; i < n; ++i) {
        RVO::Vector2 d = goals[i] - sim.getAgentPosition(i);
        if (RVO::abs(d) > 1.0f) d = RVO::normalize(d);
        sim.setAgentPrefVelocity(i, d);
      }
      const auto t0 = std::chrono::steady_clock::now();
      sim.doStep();
      micros += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      ++steps;
    }
  }
  std::printf("RVO2 doStep, %2d agents: %.3f us\n", n, micros / steps);
  return 0;
}
