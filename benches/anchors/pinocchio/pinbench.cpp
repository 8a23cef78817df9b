// Pinocchio (C++, its header templates compiled here with -O3 -march=native) per-call times, as
// the same-run anchor of benches/dynamics.rs. Adapted from the recipe in shared/bench/pinocchio
// (pinbench.cpp there): the same calls, but run as a server so that the Rust bench can
// interleave its own batches with Pinocchio's, batch by batch, on the same configurations.
//
// Usage: pinbench MODEL.txt SEQ.txt
//   MODEL.txt  a model saved by export_model.py (Pinocchio text serialization, so that no
//              prebuilt parser library compiled with other Eigen flags shares objects with
//              this translation unit)
//   SEQ.txt    "K nv" then K lines of q, qd, qdd, tau (4·nv numbers): call k of a batch uses
//              state k mod K, exactly as the Rust side does
// Prints "ready <nv>", then answers each stdin line "<algorithm> <iterations>" with the mean
// time per call of one batch of that many calls, in µs ("quit" ends).
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>
using namespace pinocchio;

int main(int argc, char** argv) {
  if (argc != 3) { std::fprintf(stderr, "usage: pinbench MODEL.txt SEQ.txt\n"); return 2; }
  Model m; m.loadFromText(argv[1]);
  Data d(m);
  std::ifstream seq(argv[2]);
  int K = 0, nv = 0;
  seq >> K >> nv;
  if (!seq || K <= 0 || nv != m.nv) { std::fprintf(stderr, "SEQ.txt: bad header or nv != %d\n", (int)m.nv); return 2; }
  std::vector<Eigen::VectorXd> q(K), v(K), a(K), tau(K);
  for (int k = 0; k < K; ++k) {
    for (auto* x : {&q[k], &v[k], &a[k], &tau[k]}) {
      x->resize(nv);
      for (int j = 0; j < nv; ++j) seq >> (*x)[j];
    }
  }
  if (!seq) { std::fprintf(stderr, "SEQ.txt: fewer than %d states\n", K); return 2; }
  if (!m.existFrame("tool_tip")) { std::fprintf(stderr, "model has no frame tool_tip\n"); return 2; }
  const FrameIndex fid = m.getFrameId("tool_tip");
  Data::Matrix6x J(6, m.nv); J.setZero();
  volatile double sink = 0;
  std::printf("ready %d\n", (int)m.nv); std::fflush(stdout);

  std::string alg; long n = 0;
  while (std::cin >> alg) {
    if (alg == "quit") break;
    std::cin >> n;
    using clk = std::chrono::steady_clock;
    auto t0 = clk::now();
    if (alg == "fk") {
      for (long k = 0; k < n; ++k) { forwardKinematics(m, d, q[k % K]); updateFramePlacement(m, d, fid); sink += d.oMf[fid].translation()[0]; }
    } else if (alg == "jacobian") {
      for (long k = 0; k < n; ++k) { computeFrameJacobian(m, d, q[k % K], fid, LOCAL_WORLD_ALIGNED, J); sink += J(0, 0); }
    } else if (alg == "rnea") {
      for (long k = 0; k < n; ++k) sink += rnea(m, d, q[k % K], v[k % K], a[k % K])[0];
    } else if (alg == "crba") {  // default convention (LOCAL); fills the upper triangle only
      for (long k = 0; k < n; ++k) sink += crba(m, d, q[k % K])(0, nv - 1);
    } else if (alg == "crba_world") {  // world-frame composite inertias, as hfpc; upper triangle
      for (long k = 0; k < n; ++k) sink += crba(m, d, q[k % K], Convention::WORLD)(0, nv - 1);
    } else if (alg == "crba_sym") {  // the full symmetric matrix, as hfpc returns it
      for (long k = 0; k < n; ++k) {
        crba(m, d, q[k % K]);
        d.M.triangularView<Eigen::StrictlyLower>() = d.M.transpose();
        sink += d.M(nv - 1, 0);
      }
    } else if (alg == "aba") {
      for (long k = 0; k < n; ++k) sink += aba(m, d, q[k % K], v[k % K], tau[k % K])[0];
    } else if (alg == "regressor") {
      for (long k = 0; k < n; ++k) sink += computeJointTorqueRegressor(m, d, q[k % K], v[k % K], a[k % K])(0, 0);
    } else if (alg == "coriolis") {
      for (long k = 0; k < n; ++k) sink += computeCoriolisMatrix(m, d, q[k % K], v[k % K])(0, 0);
    } else {
      std::printf("error unknown algorithm %s\n", alg.c_str()); std::fflush(stdout); continue;
    }
    double us = std::chrono::duration<double>(clk::now() - t0).count() / n * 1e6;
    std::printf("%.6f\n", us); std::fflush(stdout);
  }
  return 0;
}
