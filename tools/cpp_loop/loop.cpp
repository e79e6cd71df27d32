// A measured prototype, not part of the package: the paper's closed loop (NSMC with the
// eq24 Adaline, zero-order hold, RK4 on the manifold with pinocchio::aba, saturation) written
// in C++ against the same Pinocchio, to show what the loop costs without Python's per-call
// overhead. Called from tools/cpp_loop/run.py through ctypes; see tools/cpp_loop/README.md.
#include <chrono>
#include <cmath>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/serialization.hpp>

using Vec = Eigen::VectorXd;
using Map = Eigen::Map<const Eigen::VectorXd>;

static double sgn(double x) { return (x > 0) - (x < 0); }

extern "C" int nsmc_loop(const char* model_file, int steps, double dt, int substeps, const double* ref_q, const double* ref_v,
                         const double* ref_a, const double* q0, const double* v0, const double* kd_, const double* alpha_,
                         const double* ki_, double k, double lam, double gamma, double* out_q, double* out_tau,
                         double* seconds) {
  pinocchio::Model model;
  model.loadFromBinary(std::string(model_file));  // written by run.py: the very model nsmc simulates
  pinocchio::Data data(model);
  const int n = model.nv, nq = model.nq, p = 4 * n;
  Map kd(kd_, n), alpha(alpha_, n), ki(ki_, n);
  const Vec limit = model.upperEffortLimit.unaryExpr([](double x) { return x > 0 ? x : INFINITY; });
  const Vec origin = pinocchio::neutral(model);
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(p, n);
  Vec q = Map(q0, nq), v = Map(v0, n), sigma = Vec::Zero(n), x(p), tau(n), S0(n);
  Vec dq(n), dv(n), S_d(n), S_q(n), v_r(n), S_r(n), a_cont(n), sign_Sq(n), x_prev(p), S_r_prev(n);
  Vec a1(n), a2(n), a3(n), a4(n), v2(n), v3(n), v4(n), qs(nq);
  const double h = dt / substeps;

  auto tic = std::chrono::steady_clock::now();
  for (int step = 0; step <= steps; ++step) {
    const double t = step * dt;
    Map qd(ref_q + step * nq, nq), vd(ref_v + step * n, n), ad(ref_a + step * n, n);
    // --- the law (Theorem 1), as controllers/neuro_sliding_mode.py ---
    if (step > 0) {  // forward Euler over the period that just ended
      sigma += dt * sign_Sq;
      W.noalias() -= dt * gamma * x_prev * S_r_prev.transpose();
    }
    pinocchio::difference(model, qd, q, dq);
    dv = v - vd;
    if (step == 0) S0 = dv + alpha.cwiseProduct(dq);
    S_d = S0.array() * (-k * t * Eigen::ArrayXd::Ones(n)).exp();
    S_q = dv + alpha.cwiseProduct(dq) - S_d;
    v_r = vd - alpha.cwiseProduct(dq) + S_d - ki.cwiseProduct(sigma);
    S_r = v - v_r;
    a_cont = ad - alpha.cwiseProduct(dv) - k * S_d - ki.cwiseProduct((lam * S_q).array().tanh().matrix());
    Vec qt(n);
    pinocchio::difference(model, origin, q, qt);
    x << qt, v, v_r, a_cont;
    tau = -kd.cwiseProduct(S_r) + W.transpose() * x;
    sign_Sq = S_q.unaryExpr([](double s) { return sgn(s); });
    x_prev = x;
    S_r_prev = S_r;
    tau = tau.cwiseMax(-limit).cwiseMin(limit);
    Eigen::Map<Vec>(out_q + step * nq, nq) = q;
    Eigen::Map<Vec>(out_tau + step * n, n) = tau;
    if (step == steps) break;
    // --- the plant: RK4 with tau held, q advanced on the manifold ---
    for (int s = 0; s < substeps; ++s) {
      a1 = pinocchio::aba(model, data, q, v, tau);
      v2 = v + 0.5 * h * a1;
      pinocchio::integrate(model, q, 0.5 * h * v, qs);
      a2 = pinocchio::aba(model, data, qs, v2, tau);
      v3 = v + 0.5 * h * a2;
      pinocchio::integrate(model, q, 0.5 * h * v2, qs);
      a3 = pinocchio::aba(model, data, qs, v3, tau);
      v4 = v + h * a3;
      pinocchio::integrate(model, q, h * v3, qs);
      a4 = pinocchio::aba(model, data, qs, v4, tau);
      pinocchio::integrate(model, q, (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4), qs);
      q = qs;
      v += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    }
  }
  seconds[0] = std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
  // the floor, in the same process: aba alone, 4 calls per substep on the logged states
  tic = std::chrono::steady_clock::now();
  for (int step = 0; step < steps; ++step)
    for (int c = 0; c < 4 * substeps; ++c)
      a1 = pinocchio::aba(model, data, Map(out_q + step * nq, nq), v, Map(out_tau + step * n, n));
  seconds[1] = std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
  return 0;
}
