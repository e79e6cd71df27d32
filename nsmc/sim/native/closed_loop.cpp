// The whole closed loop of nsmc.sim.simulator.simulate in C++: sensing, the law, saturation,
// actuator faults, disturbances, the payload switch, the plant (Stepper, every integrator and
// its substeps), logging, the divergence test, and the end-effector positions and errors the
// Result holds. Compiled beside plant_step.cpp and linked into the same extension module
// (nsmc.sim.native_build); driven by nsmc/sim/compiled_loop.py, which resets the Python law first and hands its resolved gains
// and state here, so both engines start from the same numbers.
//
// The laws are the Python ones (controllers/*.py) written out operation by operation in
// numpy's order, each rounded once (no FMA: see native_build.FLAGS). Where they cannot be the
// same bits: numpy's exp and tanh are its own SIMD code, not the C library's, and np.dot goes to
// BLAS, which sums in its own order; these differ by an ulp now and then
// (tests/test_compiled_loop.py holds the two engines to 1e-12 rad).
//
// Arrays come in and go out through the buffer protocol (C-contiguous float64, allocated by
// Python), so no numpy C-API call is made here; the loop itself runs without the GIL.
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <deque>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "stepper.hpp"

namespace {

using namespace nsmc_native;

// Every Pinocchio call below takes the argument types of the wheel's explicit instantiations
// (VectorXd, or Ref<const VectorXd>), so it links to libpinocchio_default's compiled code rather
// than instantiating the algorithm here (which also keeps the build's time and memory down).

// One run's arguments: a dict of named values, its buffers held until the run ends.
class Spec {
 public:
  explicit Spec(PyObject* dict) : dict_(dict) {}
  Spec(const Spec&) = delete;
  Spec& operator=(const Spec&) = delete;
  ~Spec() {
    for (Py_buffer& view : views_) PyBuffer_Release(&view);
  }

  PyObject* item(const char* key) const {
    PyObject* value = PyDict_GetItemString(dict_, key);  // borrowed
    if (value == nullptr) throw std::runtime_error(std::string("closed loop: missing '") + key + "'");
    return value;
  }
  bool has(const char* key) const {
    PyObject* value = PyDict_GetItemString(dict_, key);
    return value != nullptr && value != Py_None;
  }
  double number(const char* key) const {
    const double x = PyFloat_AsDouble(item(key));
    if (PyErr_Occurred()) throw std::runtime_error(std::string("closed loop: '") + key + "' is not a number");
    return x;
  }
  long integer(const char* key) const {
    const long x = PyLong_AsLong(item(key));
    if (PyErr_Occurred()) throw std::runtime_error(std::string("closed loop: '") + key + "' is not an integer");
    return x;
  }
  bool flag(const char* key) const { return PyObject_IsTrue(item(key)) == 1; }
  std::string text(const char* key) const {
    Py_ssize_t size = 0;
    const char* data = PyUnicode_AsUTF8AndSize(item(key), &size);
    if (data == nullptr) throw std::runtime_error(std::string("closed loop: '") + key + "' is not a string");
    return std::string(data, size);
  }
  // `count` float64 values, read-only (nullptr if the key is None and `optional`)
  const double* in(const char* key, Py_ssize_t count, bool optional = false) { return buffer(key, count, false, optional); }
  // `count` float64 values the loop writes (Python allocated them)
  double* out(const char* key, Py_ssize_t count, bool optional = false) { return buffer(key, count, true, optional); }
  Spec sub(const char* key) const {
    PyObject* value = item(key);
    if (!PyDict_Check(value)) throw std::runtime_error(std::string("closed loop: '") + key + "' is not a dict");
    return Spec(value);
  }

 private:
  double* buffer(const char* key, Py_ssize_t count, bool writable, bool optional) {
    PyObject* value = item(key);
    if (value == Py_None && optional) return nullptr;
    Py_buffer view;
    const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(value, &view, flags) != 0) {
      PyErr_Clear();
      throw std::runtime_error(std::string("closed loop: '") + key + "' is not a C-contiguous" +
                               (writable ? " writable" : "") + " float64 array");
    }
    views_.push_back(view);
    if (view.itemsize != 8 || view.format == nullptr || std::strcmp(view.format, "d") != 0 ||
        view.len != count * static_cast<Py_ssize_t>(sizeof(double)))
      throw std::runtime_error(std::string("closed loop: '") + key + "' needs " + std::to_string(count) + " float64 values");
    return static_cast<double*>(view.buf);
  }
  PyObject* dict_;
  std::vector<Py_buffer> views_;
};

using RowMap = Eigen::Map<const Vector>;

// A per-DOF vector from a Spec key.
Vector vector_of(Spec& spec, const char* key, Eigen::Index n) { return RowMap(spec.in(key, n), n); }

// q1 ⊖ q0. On a model whose every joint is a vector space (revolute, prismatic: the Python
// side's simulator._vector_space) Pinocchio's difference is q1 − q0 joint by joint, the same
// bits; the subtraction spares its joint visitor (about 40 ns a call).
thread_local bool vector_space = false;  // set per run (runs on threads may have different robots)
void difference(const pinocchio::Model& model, const Vector& q0, const Vector& q1, Vector& out) {
  if (vector_space) {
    out = q1 - q0;
  } else {
    pinocchio::difference(model, q0, q1, out);
  }
}

// Steps between two looks at Python's signals (Ctrl-C) during a run: a few ms of loop.
constexpr Py_ssize_t SIGNAL_EVERY = 1000;

double sign_of(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x)); }  // np.sign (NaN stays)

// D q̇ + F tanh(q̇/v_s), nsmc.sim.joint_losses (computed torque's compensation)
struct Losses {
  Vector damping, friction;
  bool has_friction = false, lossless = true;
  double smoothing = 0.02;
  void load(Spec& p, Eigen::Index n) {
    damping = vector_of(p, "damping", n);
    has_friction = p.has("friction");
    friction = has_friction ? vector_of(p, "friction", n) : Vector::Zero(n);
    lossless = p.flag("lossless");
    smoothing = p.number("smoothing");
  }
  void add_to(Vector& tau, const Vector& v) const {  // tau + joint_losses(D, F, v)
    if (lossless) return;
    for (Eigen::Index i = 0; i < tau.size(); ++i) {
      double loss = damping[i] * v[i];
      if (has_friction) loss = loss + friction[i] * std::tanh(v[i] / smoothing);
      tau[i] = tau[i] + loss;
    }
  }
};

// A control law: compute(t, q, q̇, reference row) → τ, then its state advances as the Python one's
// (its _pending / _advance); `switches`, when logged, gets the step's discontinuous decision per DOF.
struct Law {
  virtual ~Law() = default;
  virtual void compute(double t, const Vector& q, const Vector& v, const Vector& qd, const double* vd, const double* ad,
                       Vector& tau, double* switches) = 0;
};

// controllers/neuro_sliding_mode.py
struct NeuroSlidingMode : Law {
  const pinocchio::Model& model;
  Eigen::Index n, p;
  Vector neg_k, neg_kd, ki, lam, alpha, gamma, S0, origin, tau_max, alpha0, alpha_c;
  Vector rates;  // one rate per weight (p × n, row-major) when the friction weights have their own
  bool per_weight = false;
  double* sigma;  // the Python law's own σ and Ŵ (p × n, row-major), advanced in place
  double* weights;
  std::vector<int> blocks;
  bool bias, friction_inputs, anti_windup, tbg, velocity_filter;
  double friction_velocity, leakage, t0, tbg_time, tbg_delta, tbg_t0;
  Vector velocity_cutoff, v_filtered;  // the law's own velocity low-pass (velocity_filter), from the first reading
  bool have_v_filtered = false;
  // the step's pending update (t, sign S_q, X, S_r)
  bool pending = false;
  double t_prev = 0.0;
  Vector sign_pending, x, S_r_pending, dq, dv, alpha_dq, S_d, dS_d, S_q, v_r, S_r, a_cont, alpha_t, dalpha_t, q_t;

  NeuroSlidingMode(const pinocchio::Model& model_, Spec& s) : model(model_), n(model_.nv) {
    neg_k = vector_of(s, "neg_k", n);
    neg_kd = vector_of(s, "neg_kd", n);
    ki = vector_of(s, "ki", n);
    lam = vector_of(s, "lam", n);
    alpha = vector_of(s, "alpha", n);
    gamma = vector_of(s, "gamma", n);
    S0 = vector_of(s, "S0", n);
    origin = vector_of(s, "origin", model.nq);
    PyObject* names = s.item("blocks");
    for (Py_ssize_t i = 0; i < PySequence_Size(names); ++i) {
      PyObject* item = PySequence_GetItem(names, i);
      blocks.push_back(static_cast<int>(PyLong_AsLong(item)));
      Py_XDECREF(item);
    }
    bias = s.flag("bias");
    friction_inputs = s.has("friction_velocity");
    friction_velocity = friction_inputs ? s.number("friction_velocity") : 1.0;
    leakage = s.number("leakage");
    anti_windup = s.has("tau_max");
    if (anti_windup) tau_max = vector_of(s, "tau_max", n);
    velocity_filter = s.has("velocity_cutoff");
    if (velocity_filter) {
      velocity_cutoff = vector_of(s, "velocity_cutoff", n);
      v_filtered.resize(n);
    }
    t0 = s.number("t0");
    tbg = s.flag("tbg");
    if (tbg) {
      tbg_time = s.number("tbg_time");
      tbg_delta = s.number("tbg_delta");
      tbg_t0 = s.number("tbg_t0");
      alpha0 = vector_of(s, "alpha0", n);
      alpha_c = vector_of(s, "alpha_c", n);
    }
    p = static_cast<Eigen::Index>(blocks.size()) * n + (friction_inputs ? n : 0) + (bias ? 1 : 0);
    per_weight = s.has("rates");
    if (per_weight) rates = vector_of(s, "rates", p * n);
    sigma = s.out("sigma", n);
    weights = s.out("weights", p * n);
    for (Vector* y : {&sign_pending, &S_r_pending, &dq, &dv, &alpha_dq, &S_d, &dS_d, &S_q, &v_r, &S_r, &a_cont, &alpha_t,
                      &dalpha_t, &q_t})
      y->resize(n);
    x.resize(p);
  }

  // TimeBaseGenerator.alpha: (α(t), α̇(t)), Python's float ** as pow
  void tbg_alpha(double t) {
    double r = (t - tbg_t0) / tbg_time, xi = 1.0, dxi = 0.0, ddxi = 0.0;
    if (r < 1.0) {
      r = std::max(r, 0.0);
      xi = std::pow(r, 3.0) * ((10.0 - 15.0 * r) + 6.0 * std::pow(r, 2.0));
      dxi = std::pow(r, 2.0) * ((30.0 - 60.0 * r) + 30.0 * std::pow(r, 2.0)) / tbg_time;
      ddxi = r * ((60.0 - 180.0 * r) + 120.0 * std::pow(r, 2.0)) / std::pow(tbg_time, 2.0);
    }
    const double den = (1.0 - xi) + tbg_delta;
    const double shape = dxi / den;
    const double dshape = (ddxi * den + std::pow(dxi, 2.0)) / std::pow(den, 2.0);
    for (Eigen::Index i = 0; i < n; ++i) {
      alpha_t[i] = alpha0[i] * shape + alpha_c[i];
      dalpha_t[i] = alpha0[i] * dshape;
    }
  }

  // _advance: σ += T sign(S_q); Ŵ ← Ŵ (1 − T σ_l); Ŵ −= T (X (Γ S_r)ᵀ)   (28)
  void advance(double t) {
    if (!pending) return;
    const double dt = t - t_prev;
    for (Eigen::Index j = 0; j < n; ++j) sigma[j] = sigma[j] + dt * sign_pending[j];
    if (leakage != 0.0) {
      const double keep = 1.0 - dt * leakage;
      for (Eigen::Index i = 0; i < p * n; ++i) weights[i] = weights[i] * keep;
    }
    if (per_weight)
      for (Eigen::Index i = 0; i < p; ++i)
        for (Eigen::Index j = 0; j < n; ++j)
          weights[i * n + j] = weights[i * n + j] - dt * (x[i] * (rates[i * n + j] * S_r_pending[j]));
    else
      for (Eigen::Index i = 0; i < p; ++i)
        for (Eigen::Index j = 0; j < n; ++j) weights[i * n + j] = weights[i * n + j] - dt * (x[i] * (gamma[j] * S_r_pending[j]));
    pending = false;
  }

  void compute(double t, const Vector& q, const Vector& v_measured, const Vector& qd, const double* vd, const double* ad,
               Vector& tau, double* switches) override {
    if (velocity_filter) {  // _filtered: v_f ← v_f + (1 − e^{−2π f_v T})(q̇ − v_f), exact over the period that ended
      if (!have_v_filtered || !pending)
        v_filtered = v_measured;
      else
        for (Eigen::Index j = 0; j < n; ++j) {
          const double blend = velocity_cutoff[j] > 0 ? 1.0 - std::exp(-2.0 * M_PI * velocity_cutoff[j] * (t - t_prev)) : 1.0;
          v_filtered[j] = v_filtered[j] + blend * (v_measured[j] - v_filtered[j]);
        }
      have_v_filtered = true;
    }
    const Vector& v = velocity_filter ? v_filtered : v_measured;
    advance(t);
    if (tbg) tbg_alpha(t);
    const Vector& a = tbg ? alpha_t : alpha;
    difference(model, qd, q, dq);
    const double elapsed = t - t0;
    for (Eigen::Index j = 0; j < n; ++j) {
      dv[j] = v[j] - vd[j];
      alpha_dq[j] = a[j] * dq[j];
      const double S = dv[j] + alpha_dq[j];                         // (11)
      S_d[j] = S0[j] * std::exp(neg_k[j] * elapsed);                // (12)
      dS_d[j] = neg_k[j] * S_d[j];
      S_q[j] = S - S_d[j];                                          // (10)
      v_r[j] = ((vd[j] - alpha_dq[j]) + S_d[j]) - ki[j] * sigma[j];  // (9)
      S_r[j] = v[j] - v_r[j];                                       // (8)
      double ac = ad[j] - a[j] * dv[j];                             // (16), term by term
      if (tbg) ac = ac - dalpha_t[j] * dq[j];
      a_cont[j] = (ac + dS_d[j]) - ki[j] * std::tanh(lam[j] * S_q[j]);
    }
    // X: the input set's blocks in order, then the friction inputs, then the bias
    Eigen::Index at = 0;
    bool have_q = false;
    for (int b : blocks) {
      const Vector* block = nullptr;
      if (b == 0) {
        if (!have_q) difference(model, origin, q, q_t);
        have_q = true;
        block = &q_t;
      } else if (b == 1) {
        block = &v;
      } else if (b == 2) {
        block = &v_r;
      } else {
        block = &a_cont;
      }
      x.segment(at, n) = *block;
      at += n;
    }
    if (friction_inputs)
      for (Eigen::Index j = 0; j < n; ++j) x[at++] = std::tanh(v_r[j] / friction_velocity);
    if (bias) x[at++] = 1.0;
    for (Eigen::Index j = 0; j < n; ++j) {  // τ = −K_d S_r + Xᵀ Ŵ  (26)
      double out = 0.0;
      for (Eigen::Index i = 0; i < p; ++i) out += x[i] * weights[i * n + j];
      tau[j] = neg_kd[j] * S_r[j] + out;
      double sign = sign_of(S_q[j]), s_r = S_r[j];
      if (anti_windup && std::abs(tau[j]) >= tau_max[j]) sign = s_r = 0.0;  // hold σ_j and neuron j
      sign_pending[j] = sign;
      S_r_pending[j] = s_r;
      if (switches) switches[j] = sign;
    }
    t_prev = t;
    pending = true;
  }
};

// controllers/computed_torque.py and computed_torque_integral.py (integral = false: plain CT)
struct ComputedTorque : Law {
  pinocchio::Model model;
  pinocchio::Data data;
  Eigen::Index n;
  Vector kp, kv, ki, tau_max, dq, a_cmd, dq_pending;
  double* z = nullptr;  // the Python law's ∫Δq, advanced in place (CT+I)
  Losses losses;
  bool integral, pending = false;
  double t_prev = 0.0;

  ComputedTorque(const std::string& text, Spec& s, bool integral_) : integral(integral_) {
    model = model_of(text);
    data = pinocchio::Data(model);
    n = model.nv;
    kp = vector_of(s, "kp", n);
    kv = vector_of(s, "kv", n);
    losses.load(s, n);
    if (integral) {
      ki = vector_of(s, "ki", n);
      tau_max = vector_of(s, "tau_max", n);
      z = s.out("z", n);
    }
    dq.resize(n);
    a_cmd.resize(n);
    dq_pending.resize(n);
  }

  void compute(double t, const Vector& q, const Vector& v, const Vector& qd, const double* vd, const double* ad, Vector& tau,
               double* switches) override {
    if (integral && pending) {  // z += T Δq (held joints add 0)
      const double dt = t - t_prev;
      for (Eigen::Index j = 0; j < n; ++j) z[j] = z[j] + dt * dq_pending[j];
    }
    difference(model, qd, q, dq);
    for (Eigen::Index j = 0; j < n; ++j) {
      a_cmd[j] = (ad[j] - kv[j] * (v[j] - vd[j])) - kp[j] * dq[j];
      if (integral) a_cmd[j] = a_cmd[j] - ki[j] * z[j];
    }
    tau = pinocchio::rnea(model, data, ConstRef(q), ConstRef(v), ConstRef(a_cmd));
    losses.add_to(tau, v);
    if (!integral) return;
    for (Eigen::Index j = 0; j < n; ++j) {  // clamping: hold z_j while τ_j saturates and Δq_j winds it further
      const bool winding = std::abs(tau[j]) >= tau_max[j] && -dq[j] * tau[j] > 0.0;
      dq_pending[j] = winding ? 0.0 : dq[j];
      if (switches) switches[j] = winding ? 1.0 : 0.0;
    }
    t_prev = t;
    pending = true;
  }
};

// controllers/pd_gravity.py
struct PDGravity : Law {
  pinocchio::Model model;
  pinocchio::Data data;
  Vector kp, kv, dq;

  PDGravity(const std::string& text, Spec& s) {
    model = model_of(text);
    data = pinocchio::Data(model);
    kp = vector_of(s, "kp", model.nv);
    kv = vector_of(s, "kv", model.nv);
    dq.resize(model.nv);
  }

  void compute(double, const Vector& q, const Vector& v, const Vector& qd, const double* vd, const double*, Vector& tau,
               double*) override {
    difference(model, qd, q, dq);
    const Vector& g = pinocchio::computeGeneralizedGravity(model, data, ConstRef(q));
    for (Eigen::Index j = 0; j < model.nv; ++j) tau[j] = ((-kp[j]) * dq[j] - kv[j] * (v[j] - vd[j])) + g[j];
  }
};

// controllers/sliding_mode.py
struct SlidingMode : Law {
  pinocchio::Model model;
  pinocchio::Data data;
  Vector lam, kd, k, dq, s, a_ref;
  double phi;
  bool model_term;

  SlidingMode(const std::string& text, Spec& p) {
    model = model_of(text);
    data = pinocchio::Data(model);
    const Eigen::Index n = model.nv;
    lam = vector_of(p, "lam", n);
    kd = vector_of(p, "kd", n);
    k = vector_of(p, "k", n);
    phi = p.number("phi");
    model_term = p.flag("model_term");
    dq.resize(n);
    s.resize(n);
    a_ref.resize(n);
  }

  void compute(double, const Vector& q, const Vector& v, const Vector& qd, const double* vd, const double* ad, Vector& tau,
               double* switches) override {
    difference(model, qd, q, dq);
    for (Eigen::Index j = 0; j < model.nv; ++j) {
      const double dv = v[j] - vd[j];
      s[j] = dv + lam[j] * dq[j];  // s = Δq̇ + ΛΔq
      const double sw = phi == 0.0 ? sign_of(s[j]) : std::min(std::max(s[j] / phi, -1.0), 1.0);  // sign(s) or sat(s/φ)
      tau[j] = (-kd[j]) * s[j] - k[j] * sw;
      a_ref[j] = ad[j] - lam[j] * dv;
      if (switches) switches[j] = phi == 0.0 ? sw : 0.0;
    }
    if (model_term) {
      const Vector& extra = pinocchio::rnea(model, data, ConstRef(q), ConstRef(v), ConstRef(a_ref));
      for (Eigen::Index j = 0; j < model.nv; ++j) tau[j] = tau[j] + extra[j];
    }
  }
};

// controllers/slotine_li.py with nsmc/control/regressor.py's polarised two-velocity regressor
struct SlotineLi : Law {
  pinocchio::Model model, weightless;  // weightless: the same bodies, gravity zero (Y₀)
  pinocchio::Data data, weightless_data;
  Eigen::Index n, m;
  Vector lam, kd, Gamma, box_low, box_high, dq, S_r, v_r, a_r, u, d, zero, step_S_r;
  Eigen::MatrixXd Y, step_Y;
  double* pi_hat;  // the Python law's π̂, adapted in place
  bool box, pending = false;
  double t_prev = 0.0;

  SlotineLi(const std::string& text, Spec& s) {
    model = model_of(text);
    data = pinocchio::Data(model);
    weightless = model;
    weightless.gravity.setZero();
    weightless_data = pinocchio::Data(weightless);
    n = model.nv;
    m = 10 * (model.njoints - 1);
    lam = vector_of(s, "lam", n);
    kd = vector_of(s, "kd", n);
    Gamma = vector_of(s, "Gamma", m);
    pi_hat = s.out("pi_hat", m);
    box = s.has("box_low");
    if (box) {
      box_low = vector_of(s, "box_low", m);
      box_high = vector_of(s, "box_high", m);
    }
    for (Vector* y : {&dq, &S_r, &v_r, &a_r, &u, &d, &step_S_r}) y->resize(n);
    zero = Vector::Zero(n);
    Y.resize(n, m);
  }

  void compute(double t, const Vector& q, const Vector& v, const Vector& qd, const double* vd, const double* ad, Vector& tau,
               double*) override {
    if (pending) {  // π̂ −= T Γ Y_rᵀ S_r, then the box
      const double dt = t - t_prev;
      for (Eigen::Index i = 0; i < m; ++i) {
        double g = 0.0;
        for (Eigen::Index j = 0; j < n; ++j) g += step_Y(j, i) * step_S_r[j];
        pi_hat[i] = pi_hat[i] - (dt * Gamma[i]) * g;
        if (box) pi_hat[i] = std::min(std::max(pi_hat[i], box_low[i]), box_high[i]);
      }
    }
    difference(model, qd, q, dq);
    for (Eigen::Index j = 0; j < n; ++j) {
      const double dv = v[j] - vd[j];
      S_r[j] = dv + lam[j] * dq[j];  // S_r = Δq̇ + ΛΔq
      v_r[j] = v[j] - S_r[j];        // q̇_r = q̇_d − ΛΔq
      a_r[j] = ad[j] - lam[j] * dv;  // q̈_r = q̈_d − ΛΔq̇
      u[j] = 0.5 * (v[j] + v_r[j]);
      d[j] = 0.5 * (v[j] - v_r[j]);
    }
    // Y(q, v, w, a) = Y(q, u, a) − Y₀(q, d, 0)
    const Vector qv = q;
    Y = pinocchio::computeJointTorqueRegressor(model, data, qv, u, a_r);
    Y -= pinocchio::computeJointTorqueRegressor(weightless, weightless_data, qv, d, zero);
    for (Eigen::Index j = 0; j < n; ++j) {  // τ = Y_r π̂ − K_d S_r
      double out = 0.0;
      for (Eigen::Index i = 0; i < m; ++i) out += Y(j, i) * pi_hat[i];
      tau[j] = out - kd[j] * S_r[j];
    }
    step_Y = Y;
    step_S_r = S_r;
    t_prev = t;
    pending = true;
  }
};

std::unique_ptr<Law> make_law(const std::string& name, const pinocchio::Model& plant_model, Spec& spec) {
  Spec params = spec.sub("law_params");
  if (name == "neuro_sliding_mode") return std::make_unique<NeuroSlidingMode>(plant_model, params);
  const std::string text = spec.text("law_model");
  if (name == "computed_torque") return std::make_unique<ComputedTorque>(text, params, false);
  if (name == "computed_torque_integral") return std::make_unique<ComputedTorque>(text, params, true);
  if (name == "pd_gravity") return std::make_unique<PDGravity>(text, params);
  if (name == "sliding_mode") return std::make_unique<SlidingMode>(text, params);
  if (name == "slotine_li") return std::make_unique<SlotineLi>(text, params);
  throw std::runtime_error("closed loop: no compiled law '" + name + "'");
}

// Sensor.measure of nsmc.sim.scenario, with the noise drawn by numpy beforehand (one row per step)
struct Sensing {
  bool ideal = true, finite_difference = false, filtered = false, per_joint = false, have_filtered = false;
  const double *q_noise = nullptr, *v_noise = nullptr;
  double resolution = 0.0, dt = 1e-3, blend = 1.0;
  long delay = 0;
  Vector origin, u, previous_q, q_meas, v_meas, step, v_filtered;
  std::deque<std::pair<Vector, Vector>> queue;  // the delay's last d + 1 measurements, oldest first
  const Vector* out_q = nullptr;  // what the law reads: the newest or the delayed measurement
  const Vector* out_v = nullptr;

  void load(Spec& s, const pinocchio::Model& model, Py_ssize_t rows) {
    ideal = s.flag("sensing_ideal");
    if (ideal) return;
    const Eigen::Index n = model.nv;
    q_noise = s.in("q_noise", rows * n, true);
    v_noise = s.in("v_noise", rows * n, true);
    resolution = s.number("resolution");
    finite_difference = s.flag("finite_difference");
    dt = s.number("dt");
    origin = vector_of(s, "origin", model.nq);
    previous_q = vector_of(s, "previous_q", model.nq);
    u.resize(n);
    q_meas.resize(model.nq);
    v_meas.resize(n);
    per_joint = s.has("steps");  // encoders per joint type (Sensing.steps), else the one resolution
    if (per_joint) step = vector_of(s, "steps", n);
    filtered = s.flag("filtered");
    if (filtered) {
      blend = s.number("blend");
      have_filtered = s.has("v_filtered");
      v_filtered = have_filtered ? vector_of(s, "v_filtered", n) : Vector::Zero(n);
    }
    delay = s.integer("delay");
    if (delay > 0) {  // the queue as the Python sensor left it after the first measurement
      const double* qq = s.in("queue_q", s.integer("queue_size") * model.nq);
      const double* qv = s.in("queue_v", s.integer("queue_size") * n);
      for (long i = 0; i < s.integer("queue_size"); ++i)
        queue.emplace_back(RowMap(qq + i * model.nq, model.nq), RowMap(qv + i * n, n));
    }
  }

  void measure(const pinocchio::Model& model, const Vector& q, const Vector& v, Py_ssize_t k) {
    const Eigen::Index n = model.nv;
    difference(model, origin, q, u);
    if (q_noise)
      for (Eigen::Index j = 0; j < n; ++j) u[j] = u[j] + q_noise[k * n + j];
    if (per_joint) {
      for (Eigen::Index j = 0; j < n; ++j)
        if (step[j] > 0) u[j] = std::nearbyint(u[j] / step[j]) * step[j];
    } else if (resolution != 0.0) {
      for (Eigen::Index j = 0; j < n; ++j) u[j] = std::nearbyint(u[j] / resolution) * resolution;  // np.round: half to even
    }
    pinocchio::integrate(model, origin, u, q_meas);
    if (finite_difference || filtered) {
      difference(model, previous_q, q_meas, v_meas);
      for (Eigen::Index j = 0; j < n; ++j) v_meas[j] = v_meas[j] / dt;
      if (filtered) {  // v_f ← v_f + b (v_fd − v_f), from the first difference on
        if (have_filtered)
          for (Eigen::Index j = 0; j < n; ++j) v_filtered[j] = v_filtered[j] + blend * (v_meas[j] - v_filtered[j]);
        else
          v_filtered = v_meas;
        have_filtered = true;
        v_meas = v_filtered;
      }
    } else if (v_noise) {
      for (Eigen::Index j = 0; j < n; ++j) v_meas[j] = v[j] + v_noise[k * n + j];
    } else {
      v_meas = v;
    }
    previous_q = q_meas;
    out_q = &q_meas;
    out_v = &v_meas;
    if (delay > 0) {  // the law reads the measurement of d periods ago
      queue.emplace_back(q_meas, v_meas);
      if (static_cast<long>(queue.size()) > delay + 1) queue.pop_front();
      out_q = &queue.front().first;
      out_v = &queue.front().second;
    }
  }
};

}  // namespace

namespace nsmc_native {

// run_loop(spec) -> (rows, diverged, controller seconds, plant seconds); see nsmc/sim/compiled_loop.py
// (declared in plant_step.cpp, whose module table holds it)
PyObject* run_loop(PyObject*, PyObject* arg) {
  if (!PyDict_Check(arg)) {
    PyErr_SetString(PyExc_TypeError, "run_loop(spec): spec must be a dict");
    return nullptr;
  }
  try {
    Spec spec(arg);
    const std::string integrator_name = spec.text("integrator");
    const Integrator integrator = integrator_name == "euler"        ? Integrator::euler
                                  : integrator_name == "rosenbrock" ? Integrator::rosenbrock
                                                                    : Integrator::rk4;
    const double v_smooth = spec.number("v_smooth"), gamma = spec.number("gamma");
    pinocchio::Model model = model_of(spec.text("model"));
    const Eigen::Index nq = model.nq, n = model.nv;
    const double* damping = spec.in("damping", n);
    const double* friction = spec.in("friction", n, true);
    const double* stribeck = spec.in("stribeck", n, true);
    const double stribeck_velocity = spec.number("stribeck_velocity");
    Stepper plant(std::move(model), damping, friction, v_smooth, gamma, stribeck, stribeck_velocity);
    std::unique_ptr<Stepper> loaded;
    if (spec.has("payload_model"))
      loaded = std::make_unique<Stepper>(model_of(spec.text("payload_model")), damping, friction, v_smooth, gamma, stribeck,
                                         stribeck_velocity);
    const double payload_on = spec.number("payload_on");
    const Py_ssize_t rows = PyObject_Length(spec.item("t"));
    const long substeps = spec.integer("substeps");
    const double h = spec.number("h");
    const double* times = spec.in("t", rows);
    const double* ref_q = spec.in("ref_q", rows * nq);
    const double* ref_v = spec.in("ref_v", rows * n);
    const double* ref_a = spec.in("ref_a", rows * n);
    const Vector limit = vector_of(spec, "limit", n);
    const Vector v_max = vector_of(spec, "v_max", n);
    const double* disturbance = spec.in("disturbance", rows * n, true);
    const double* actuator = spec.in("actuator", rows * n, true);
    // the actuators (SimulatedPlant.write): torque noise drawn by numpy (row k: write k), and a
    // first-order current loop solved exactly per substep (CurrentLoop)
    const double* torque_noise = spec.in("torque_noise", rows * n, true);
    const bool lagged = spec.has("lag_decay");
    const double lag_decay = lagged ? spec.number("lag_decay") : 0.0, lag_mean = lagged ? spec.number("lag_mean") : 0.0;
    Vector lag_state = Vector::Zero(n), motor(n);
    double* log_q = spec.out("log_q", rows * nq);
    double* log_v = spec.out("log_v", rows * n);
    double* log_tau = spec.out("log_tau_cmd", rows * n);
    double* ctrl_time = spec.out("ctrl_time", rows);
    double* log_p = spec.out("p", rows * 3);
    double* log_e = spec.out("e_q", rows * n);
    double* switches = spec.out("switches", rows * n, true);
    double* final_q = spec.out("final_q", nq);
    double* final_v = spec.out("final_v", n);
    const auto ee_frame = static_cast<pinocchio::FrameIndex>(spec.integer("ee_frame"));
    vector_space = spec.flag("vector_space");
    Sensing sensor;
    sensor.load(spec, plant.model, rows);
    std::unique_ptr<Law> law = make_law(spec.text("law"), plant.model, spec);
    bool saturating = false;
    for (Eigen::Index j = 0; j < n; ++j) saturating = saturating || std::isfinite(limit[j]);

    Vector q = vector_of(spec, "q0", nq), v = vector_of(spec, "v0", n);
    Vector q_meas = vector_of(spec, "q_meas0", nq), v_meas = vector_of(spec, "v_meas0", n);
    Vector tau_cmd(n), tau(n), q_d(nq);
    const Py_ssize_t steps = rows - 1;
    Py_ssize_t done_rows = rows;
    bool diverged = false, interrupted = false;
    // tick(k, t), called every tick_every steps after step k is logged: simulate's observer and progress
    PyObject* tick = spec.has("tick") ? spec.item("tick") : nullptr;
    const Py_ssize_t tick_every = tick != nullptr ? spec.integer("tick_every") : 1;
    double ctrl_total = 0.0, plant_total = 0.0;
    Stepper* current = &plant;
    auto tic_plant = std::chrono::steady_clock::now();

    Py_BEGIN_ALLOW_THREADS  // nothing below touches a Python object: runs on threads run in parallel
    try {
      for (Py_ssize_t k = 0; k <= steps; ++k) {
        if (k % SIGNAL_EVERY == 0 && k > 0) {  // Ctrl-C: take the GIL a moment to let Python see a signal
          Py_BLOCK_THREADS
          interrupted = PyErr_CheckSignals() != 0;
          Py_UNBLOCK_THREADS
          if (interrupted) break;
        }
        const double t = times[k];
        const Vector* qm = &q;
        const Vector* vm = &v;
        if (k > 0 && !sensor.ideal) {
          sensor.measure(plant.model, q, v, k);
          qm = sensor.out_q;
          vm = sensor.out_v;
        } else if (k == 0) {
          qm = &q_meas;
          vm = &v_meas;
        }
        // two clock reads per step: this one also ends the previous step's plant time (which so
        // includes the sensing, a few vector operations)
        const auto tic = std::chrono::steady_clock::now();
        if (k > 0) plant_total += std::chrono::duration<double>(tic - tic_plant).count();
        q_d = RowMap(ref_q + k * nq, nq);  // a VectorXd: the call is then the wheel's own compiled difference
        law->compute(t, *qm, *vm, q_d, ref_v + k * n, ref_a + k * n, tau_cmd, switches ? switches + k * n : nullptr);
        tic_plant = std::chrono::steady_clock::now();
        ctrl_time[k] = std::chrono::duration<double>(tic_plant - tic).count();
        ctrl_total += ctrl_time[k];
        Eigen::Map<Vector>(log_q + k * nq, nq) = q;
        Eigen::Map<Vector>(log_v + k * n, n) = v;
        Eigen::Map<Vector>(log_tau + k * n, n) = tau_cmd;
        if (tick != nullptr && k % tick_every == 0) {  // the observer (live viewer) and progress, with the GIL
          Py_BLOCK_THREADS
          PyObject* done = PyObject_CallFunction(tick, "nd", k, t);
          interrupted = done == nullptr;  // its exception stops the run and is raised
          Py_XDECREF(done);
          Py_UNBLOCK_THREADS
          if (interrupted) break;
        }
        if (k == steps) break;
        const bool chain = lagged || torque_noise;
        for (Eigen::Index j = 0; j < n; ++j) {
          double x = saturating ? std::min(std::max(tau_cmd[j], -limit[j]), limit[j]) : tau_cmd[j];
          if (actuator) x = x * actuator[k * n + j];
          motor[j] = x;
          if (disturbance && !chain) x = x + disturbance[k * n + j];
          tau[j] = x;
        }
        if (loaded && t >= payload_on && current != loaded.get()) current = loaded.get();
        current->q = q;
        current->v = v;
        if (!chain) {
          current->tau = tau;
          for (long i = 0; i < substeps; ++i) current->step(h, integrator);
        } else {
          for (long i = 0; i < substeps; ++i) {
            for (Eigen::Index j = 0; j < n; ++j) {
              double applied = motor[j];
              if (lagged) {  // CurrentLoop.advance: the substep's mean torque, the state to its end
                const double gap = lag_state[j] - motor[j];
                applied = motor[j] + lag_mean * gap;
                lag_state[j] = motor[j] + lag_decay * gap;
              }
              if (torque_noise) applied = applied + torque_noise[k * n + j];
              if (disturbance) applied = applied + disturbance[k * n + j];
              current->tau[j] = applied;
            }
            current->step(h, integrator);
          }
        }
        q = current->q;
        v = current->v;
        bool ok = true;
        for (Eigen::Index j = 0; j < n; ++j) ok = ok && std::abs(v[j]) <= v_max[j];
        double qq = 0.0;
        for (Eigen::Index i = 0; i < nq; ++i) qq += q[i] * q[i];
        if (!(ok && std::isfinite(qq))) {
          plant_total += std::chrono::duration<double>(std::chrono::steady_clock::now() - tic_plant).count();
          done_rows = k + 1;
          diverged = true;
          break;
        }
      }
      // what Result holds beside the logs: p (forward kinematics of the plant's own model) and Δq = q ⊖ q_d
      Vector e(n), qk(nq);
      for (Py_ssize_t k = 0; k < done_rows && !interrupted; ++k) {
        qk = RowMap(log_q + k * nq, nq);
        q_d = RowMap(ref_q + k * nq, nq);
        pinocchio::forwardKinematics(plant.model, plant.data, ConstRef(qk));
        Eigen::Map<Eigen::Vector3d>(log_p + 3 * k) = pinocchio::updateFramePlacement(plant.model, plant.data, ee_frame).translation();
        difference(plant.model, q_d, qk, e);
        Eigen::Map<Vector>(log_e + k * n, n) = e;
      }
    } catch (...) {
      Py_BLOCK_THREADS throw;
    }
    Py_END_ALLOW_THREADS
    if (interrupted) return nullptr;  // the signal's or the tick's exception is set
    Eigen::Map<Vector>(final_q, nq) = q;
    Eigen::Map<Vector>(final_v, n) = v;
    return Py_BuildValue("(nNdd)", done_rows, PyBool_FromLong(diverged), ctrl_total, plant_total);
  } catch (const std::exception& e) {
    if (!PyErr_Occurred()) PyErr_Format(PyExc_RuntimeError, "%s", e.what());
    return nullptr;
  }
}

}  // namespace nsmc_native

namespace nsmc_native {

// One tick of a law at a time, for a loop whose plant is not simulated here (a robot behind a
// driver: nsmc/sim/compiled_step.py): the closed loop's own Law, bound to a reset Python law's
// gains and state (its σ and Ŵ, z or π̂, advanced in place as the closed loop advances them).
// The Python type around it is plant_step.cpp's LawStep.
struct LawStepper {
  pinocchio::Model model;  // the law's robot (the NSMC's ⊖ reads only its joints)
  std::string model_text;  // for the model-based laws, which parse it again (model_of keeps it)
  bool vector_space = false;
  std::unique_ptr<Law> law;
  PyObject* spec = nullptr;  // the bound spec: it holds the arrays the law advances in place
  Vector q, v, qd, tau;
};

LawStepper* law_stepper_new(const std::string& model_text, bool vector_space) {
  auto stepper = std::make_unique<LawStepper>();
  stepper->model = model_of(model_text);
  stepper->model_text = model_text;
  stepper->vector_space = vector_space;
  stepper->q.resize(stepper->model.nq);
  stepper->qd.resize(stepper->model.nq);
  stepper->v.resize(stepper->model.nv);
  stepper->tau.resize(stepper->model.nv);
  return stepper.release();
}

void law_stepper_delete(LawStepper* stepper) {
  if (stepper == nullptr) return;
  Py_XDECREF(stepper->spec);
  delete stepper;
}

Eigen::Index law_stepper_nq(const LawStepper& stepper) { return stepper.model.nq; }
Eigen::Index law_stepper_nv(const LawStepper& stepper) { return stepper.model.nv; }

// bind(name, law_params): the law of that registry name, with compiled_loop._params' values
void law_stepper_bind(LawStepper& stepper, const std::string& name, PyObject* params) {
  stepper.law.reset();  // a bind that fails leaves no law, not the one before it (whose state it would advance)
  Py_CLEAR(stepper.spec);
  PyObject* spec = Py_BuildValue("{sOss}", "law_params", params, "law_model", stepper.model_text.c_str());
  if (spec == nullptr) throw std::runtime_error("law step: cannot build its spec");
  try {
    Spec view(spec);
    stepper.law = make_law(name, stepper.model, view);
  } catch (...) {
    Py_DECREF(spec);
    throw;
  }
  stepper.spec = spec;
}

// τ of one tick (q: nq values, v, q̇_d, q̈_d: nv, q_d: nq); the law's state then advances as
// the Python law's would at its next compute
void law_stepper_compute(LawStepper& stepper, double t, const double* q, const double* v, const double* qd, const double* vd,
                         const double* ad, double* tau) {
  if (!stepper.law) throw std::runtime_error("no law bound (bind failed or was never called)");
  vector_space = stepper.vector_space;
  const Eigen::Index nq = stepper.model.nq, n = stepper.model.nv;
  stepper.q = RowMap(q, nq);
  stepper.v = RowMap(v, n);
  stepper.qd = RowMap(qd, nq);
  stepper.law->compute(t, stepper.q, stepper.v, stepper.qd, vd, ad, stepper.tau, nullptr);
  Eigen::Map<Vector>(tau, n) = stepper.tau;
}

}  // namespace nsmc_native
