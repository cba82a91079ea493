// Times RVO2's RVOSimulator::doStep on CrowdNav's circle crossing (time step 0.25 s,
// neighbor_dist 10, max_neighbors 10, time_horizon 5, time_horizon_obst 5, radius 0.3 + CrowdNav's
// 0.01 margin, v_pref 1): n agents on a circle of 4 m walking to the antipodes from rest, 40 steps.
// The same agents and the same preferred velocity (v_pref toward the goal, min(v_pref, d / 0.5)
// within 0.5 m, zero within 1 mm) as `cargo bench -p socialstar-sim --bench sim -- crowd_crossing`,
// so both run the same simulation. Built and run by rvo2_reference.sh.
// Prints the mean doStep over all repetitions and the smallest mean of one 40-step repetition
// (less sensitive to other load on the machine).
#include <RVO.h>
#include <algorithm>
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
  sim.setAgentDefaults(10.0f, 10, 5.0f, 5.0f, 0.31f, 1.0f);
  std::vector<RVO::Vector2> starts, goals;
  for (int i = 0; i < n; ++i) {
    const double th = i * 2 * M_PI / n + 0.01 * i;  // a little asymmetry, as CrowdNav's noise
    starts.emplace_back(radius * std::cos(th), radius * std::sin(th));
    goals.push_back(-starts.back());
    sim.addAgent(starts.back());
  }
  long steps = 0;
  double micros = 0, best = 1e300;
  for (int rep = 0; rep < reps; ++rep) {
    for (int i = 0; i < n; ++i) {
      sim.setAgentPosition(i, starts[i]);
      sim.setAgentVelocity(i, RVO::Vector2(0, 0));
    }
    double rep_micros = 0;
    for (int k = 0; k < 40; ++k) {
      for (int i = 0; i < n; ++i) {
        const RVO::Vector2 d = goals[i] - sim.getAgentPosition(i);
        const float dist = RVO::abs(d);
        const float speed = std::min(1.0f, dist / 0.5f);
        sim.setAgentPrefVelocity(i, dist < 1e-3f ? RVO::Vector2(0, 0) : d / dist * speed);
      }
      const auto t0 = std::chrono::steady_clock::now();
      sim.doStep();
      rep_micros += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      ++steps;
    }
    micros += rep_micros;
    best = std::min(best, rep_micros / 40);
  }
  std::printf("RVO2 doStep, %2d agents: %.3f us (mean), %.3f us (best 40-step repetition)\n", n,
              micros / steps, best);
  return 0;
}
