// The plant step of nsmc.sim.plant.Plant in C++: one call per step instead of some thirty
// small Python/numpy calls. Built and loaded by nsmc/sim/native_build.py, used through
// nsmc.sim.plant.NativePlant.
//
// It is the same arithmetic, not an approximation of it: the same RK4 (and ROS2, Euler) stages
// on the manifold (q ⊕ h·q̇ by pinocchio::integrate, or q + h·q̇ where every joint is a vector
// space: the same bits), the same pinocchio::aba (the instantiation compiled into the
// Pinocchio wheel's libpinocchio_default, WORLD convention, as the Python plant calls pin.aba:
// nsmc.sim.plant.ABA_CONVENTION), and every vector operation in the order numpy does it, each
// rounded once (no -march, so no fused multiply-add). tests/test_native_plant.py checks the two
// steps bit for bit. The step itself is in stepper.hpp (closed_loop.cpp uses it too).
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <exception>
#include <list>
#include <mutex>
#include <string>
#include <utility>

#include <pinocchio/serialization.hpp>

#include "stepper.hpp"

namespace nsmc_native {

// The model a text (pinocchio's serialization) holds, parsed once per process: every run of a
// batch sends the same robot's text, and parsing it costs more than copying the model
// (planar2: about 2 million instructions per parse). The last MODELS_KEPT texts are kept.
constexpr std::size_t MODELS_KEPT = 16;

pinocchio::Model model_of(const std::string& text) {
  static std::mutex lock;
  static std::list<std::pair<std::string, pinocchio::Model>> kept;  // the most recently used first
  {
    std::lock_guard<std::mutex> guard(lock);
    for (auto it = kept.begin(); it != kept.end(); ++it) {
      if (it->first == text) {
        kept.splice(kept.begin(), kept, it);
        return kept.front().second;
      }
    }
  }
  pinocchio::Model model;
  model.loadFromString(text);  // outside the lock: other threads' runs go on meanwhile
  std::lock_guard<std::mutex> guard(lock);
  kept.emplace_front(text, model);
  if (kept.size() > MODELS_KEPT) kept.pop_back();
  return model;
}

// closed_loop.cpp: the whole closed loop, compiled beside this file
PyObject* run_loop(PyObject*, PyObject* arg);
// and one law's tick at a time (the LawStep type below wraps it)
struct LawStepper;
LawStepper* law_stepper_new(const std::string& model_text, bool vector_space);
void law_stepper_delete(LawStepper* stepper);
Eigen::Index law_stepper_nq(const LawStepper& stepper);
Eigen::Index law_stepper_nv(const LawStepper& stepper);
void law_stepper_bind(LawStepper& stepper, const std::string& name, PyObject* params);
void law_stepper_compute(LawStepper& stepper, double t, const double* q, const double* v, const double* qd, const double* vd,
                         const double* ad, double* tau);

}  // namespace nsmc_native

namespace {

using namespace nsmc_native;

struct StepperObject {
  PyObject_HEAD Stepper* stepper;
};

// A float64 vector of the given size from any array-like, or nullptr with ValueError set.
PyArrayObject* vector_arg(PyObject* obj, Eigen::Index size, const char* name) {
  auto* array = reinterpret_cast<PyArrayObject*>(PyArray_FROMANY(obj, NPY_DOUBLE, 1, 1, NPY_ARRAY_IN_ARRAY));
  if (array != nullptr && PyArray_SIZE(array) != size) {
    PyErr_Format(PyExc_ValueError, "%s needs %zd values, got %zd", name, static_cast<Py_ssize_t>(size),
                 static_cast<Py_ssize_t>(PyArray_SIZE(array)));
    Py_DECREF(array);
    return nullptr;
  }
  return array;
}

// The stepper of a Stepper object, or nullptr with RuntimeError set (its __init__ failed).
Stepper* stepper_of(StepperObject* self) {
  if (self->stepper == nullptr) PyErr_SetString(PyExc_RuntimeError, "native plant: Stepper was not initialised");
  return self->stepper;
}

PyObject* new_vector(const Vector& x) {
  npy_intp size = x.size();
  PyObject* out = PyArray_SimpleNew(1, &size, NPY_DOUBLE);
  if (out != nullptr) Eigen::Map<Vector>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(out))), size) = x;
  return out;
}

int stepper_init(StepperObject* self, PyObject* args, PyObject*) {
  const char* text = nullptr;
  Py_ssize_t length = 0;
  PyObject *damping_obj = nullptr, *friction_obj = nullptr, *stribeck_obj = Py_None;
  double v_smooth = 1.0, gamma = 1.0, stribeck_velocity = 1.0;
  if (!PyArg_ParseTuple(args, "s#OOdd|Od", &text, &length, &damping_obj, &friction_obj, &v_smooth, &gamma, &stribeck_obj,
                        &stribeck_velocity))
    return -1;
  try {
    pinocchio::Model model = model_of(std::string(text, length));
    PyArrayObject* damping = vector_arg(damping_obj, model.nv, "damping");
    if (damping == nullptr) return -1;
    PyArrayObject* friction = friction_obj == Py_None ? nullptr : vector_arg(friction_obj, model.nv, "friction");
    if (friction_obj != Py_None && friction == nullptr) {
      Py_DECREF(damping);
      return -1;
    }
    PyArrayObject* stribeck = stribeck_obj == Py_None ? nullptr : vector_arg(stribeck_obj, model.nv, "stribeck");
    if (stribeck_obj != Py_None && stribeck == nullptr) {
      Py_DECREF(damping);
      Py_XDECREF(friction);
      return -1;
    }
    delete self->stepper;
    self->stepper = new Stepper(std::move(model), static_cast<const double*>(PyArray_DATA(damping)),
                                friction ? static_cast<const double*>(PyArray_DATA(friction)) : nullptr, v_smooth, gamma,
                                stribeck ? static_cast<const double*>(PyArray_DATA(stribeck)) : nullptr, stribeck_velocity);
    Py_DECREF(damping);
    Py_XDECREF(friction);
    Py_XDECREF(stribeck);
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "native plant: %s", e.what());
    return -1;
  }
  return 0;
}

void stepper_dealloc(StepperObject* self) {
  delete self->stepper;
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

// step(q, v, tau, h, integrator[, substeps]) -> (q, v): `substeps` (default 1) steps of h
// with τ held; with five arguments it is Plant.step's signature.
PyObject* stepper_step(StepperObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 5 && nargs != 6) {
    PyErr_SetString(PyExc_TypeError, "step(q, v, tau, h, integrator[, substeps]) takes 5 or 6 arguments");
    return nullptr;
  }
  if (stepper_of(self) == nullptr) return nullptr;
  Stepper& s = *self->stepper;
  const double h = PyFloat_AsDouble(args[3]);
  const long substeps = nargs == 6 ? PyLong_AsLong(args[5]) : 1;
  const char* integrator = PyUnicode_AsUTF8(args[4]);
  if (PyErr_Occurred()) return nullptr;
  const std::string name(integrator);
  Integrator which = Integrator::rk4;
  if (name == "euler") {
    which = Integrator::euler;
  } else if (name == "rosenbrock") {
    which = Integrator::rosenbrock;
  } else if (name != "rk4") {
    PyErr_Format(PyExc_ValueError, "unknown integrator '%s'", integrator);
    return nullptr;
  }
  PyArrayObject* arrays[3] = {vector_arg(args[0], s.model.nq, "q"), vector_arg(args[1], s.model.nv, "v"),
                              vector_arg(args[2], s.model.nv, "tau")};
  PyObject* result = nullptr;
  if (arrays[0] && arrays[1] && arrays[2]) {
    s.q = Eigen::Map<const Vector>(static_cast<const double*>(PyArray_DATA(arrays[0])), s.model.nq);
    s.v = Eigen::Map<const Vector>(static_cast<const double*>(PyArray_DATA(arrays[1])), s.model.nv);
    s.tau = Eigen::Map<const Vector>(static_cast<const double*>(PyArray_DATA(arrays[2])), s.model.nv);
    try {
      for (long i = 0; i < substeps; ++i) s.step(h, which);
      PyObject* q_out = new_vector(s.q);
      PyObject* v_out = q_out ? new_vector(s.v) : nullptr;
      if (v_out) result = PyTuple_Pack(2, q_out, v_out);
      Py_XDECREF(q_out);
      Py_XDECREF(v_out);
    } catch (const std::exception& e) {
      PyErr_Format(PyExc_RuntimeError, "native plant: %s", e.what());
    }
  }
  for (PyArrayObject* a : arrays) Py_XDECREF(a);
  return result;
}

// aba_loop(q_rows, v_rows, tau_rows, calls): pinocchio::aba `calls` times on each row and
// nothing else, for nsmc bench's floor (what the plant's Pinocchio calls alone cost).
PyObject* stepper_aba_loop(StepperObject* self, PyObject* args) {
  PyObject *q_obj, *v_obj, *tau_obj;
  long calls = 0;
  if (stepper_of(self) == nullptr || !PyArg_ParseTuple(args, "OOOl", &q_obj, &v_obj, &tau_obj, &calls)) return nullptr;
  Stepper& s = *self->stepper;
  auto rows = [](PyObject* obj) {
    return reinterpret_cast<PyArrayObject*>(PyArray_FROMANY(obj, NPY_DOUBLE, 2, 2, NPY_ARRAY_IN_ARRAY));
  };
  PyArrayObject* arrays[3] = {rows(q_obj), rows(v_obj), rows(tau_obj)};
  PyObject* result = nullptr;
  if (arrays[0] && arrays[1] && arrays[2]) {
    const npy_intp count = PyArray_DIM(arrays[0], 0);
    const bool shapes_ok = PyArray_DIM(arrays[0], 1) == s.model.nq && PyArray_DIM(arrays[1], 1) == s.model.nv &&
                           PyArray_DIM(arrays[2], 1) == s.model.nv && PyArray_DIM(arrays[1], 0) == count &&
                           PyArray_DIM(arrays[2], 0) == count;
    if (!shapes_ok) {
      PyErr_SetString(PyExc_ValueError, "aba_loop needs rows of q (nq), v (nv) and tau (nv), as many of each");
    } else {
      const auto* q = static_cast<const double*>(PyArray_DATA(arrays[0]));
      const auto* v = static_cast<const double*>(PyArray_DATA(arrays[1]));
      const auto* tau = static_cast<const double*>(PyArray_DATA(arrays[2]));
      for (npy_intp k = 0; k < count; ++k) {
        s.q = Eigen::Map<const Vector>(q + k * s.model.nq, s.model.nq);
        s.v = Eigen::Map<const Vector>(v + k * s.model.nv, s.model.nv);
        s.tau = Eigen::Map<const Vector>(tau + k * s.model.nv, s.model.nv);
        for (long i = 0; i < calls; ++i)
          pinocchio::aba(s.model, s.data, ConstRef(s.q), ConstRef(s.v), ConstRef(s.tau), kAbaConvention);
      }
      result = Py_None;
      Py_INCREF(result);
    }
  }
  for (PyArrayObject* a : arrays) Py_XDECREF(a);
  return result;
}


struct LawStepObject {
  PyObject_HEAD LawStepper* stepper;
};

LawStepper* law_stepper_of(LawStepObject* self) {
  if (self->stepper == nullptr) PyErr_SetString(PyExc_RuntimeError, "law step: LawStep was not initialised");
  return self->stepper;
}

int law_step_init(LawStepObject* self, PyObject* args, PyObject*) {
  const char* text = nullptr;
  Py_ssize_t length = 0;
  int vector_space = 0;
  if (!PyArg_ParseTuple(args, "s#p", &text, &length, &vector_space)) return -1;
  try {
    LawStepper* stepper = law_stepper_new(std::string(text, length), vector_space != 0);
    law_stepper_delete(self->stepper);
    self->stepper = stepper;
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "law step: %s", e.what());
    return -1;
  }
  return 0;
}

void law_step_dealloc(LawStepObject* self) {
  law_stepper_delete(self->stepper);
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

// bind(name, params): the compiled law of that name, on a reset Python law's parameters
PyObject* law_step_bind(LawStepObject* self, PyObject* args) {
  const char* name = nullptr;
  PyObject* params = nullptr;
  if (law_stepper_of(self) == nullptr || !PyArg_ParseTuple(args, "sO!", &name, &PyDict_Type, &params)) return nullptr;
  try {
    law_stepper_bind(*self->stepper, name, params);
  } catch (const std::exception& e) {
    if (!PyErr_Occurred()) PyErr_Format(PyExc_RuntimeError, "law step: %s", e.what());
    return nullptr;
  }
  Py_RETURN_NONE;
}

// compute(t, q, v, q_d, v_d, a_d) -> τ (a new array): one tick of the bound law
PyObject* law_step_compute(LawStepObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 6) {
    PyErr_SetString(PyExc_TypeError, "compute(t, q, v, q_d, v_d, a_d) takes 6 arguments");
    return nullptr;
  }
  if (law_stepper_of(self) == nullptr) return nullptr;
  LawStepper& s = *self->stepper;
  const double t = PyFloat_AsDouble(args[0]);
  if (PyErr_Occurred()) return nullptr;
  const Eigen::Index nq = law_stepper_nq(s), n = law_stepper_nv(s);
  const Eigen::Index sizes[5] = {nq, n, nq, n, n};
  const char* names[5] = {"q", "v", "q_d", "v_d", "a_d"};
  PyArrayObject* arrays[5] = {nullptr, nullptr, nullptr, nullptr, nullptr};
  bool converted = true;
  for (int i = 0; i < 5 && converted; ++i) {  // one at a time: the first that fails is the error raised
    arrays[i] = vector_arg(args[i + 1], sizes[i], names[i]);
    converted = arrays[i] != nullptr;
  }
  PyObject* result = nullptr;
  if (converted) {
    npy_intp size = n;
    result = PyArray_SimpleNew(1, &size, NPY_DOUBLE);
    auto data = [&](int i) { return static_cast<const double*>(PyArray_DATA(arrays[i])); };
    if (result != nullptr) {
      try {
        law_stepper_compute(s, t, data(0), data(1), data(2), data(3), data(4),
                            static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(result))));
      } catch (const std::exception& e) {
        Py_CLEAR(result);
        PyErr_Format(PyExc_RuntimeError, "law step: %s", e.what());
      }
    }
  }
  for (PyArrayObject* a : arrays) Py_XDECREF(a);
  return result;
}

PyMethodDef law_step_methods[] = {
    {"bind", reinterpret_cast<PyCFunction>(law_step_bind), METH_VARARGS,
     "bind(name, params): the compiled law of that name on a reset law's parameters (nsmc/sim/compiled_step.py)"},
    {"compute", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(law_step_compute)), METH_FASTCALL,
     "compute(t, q, v, q_d, v_d, a_d) -> tau: one tick of the bound law"},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject LawStepType = {PyVarObject_HEAD_INIT(nullptr, 0)};

PyMethodDef module_methods[] = {
    {"run_loop", reinterpret_cast<PyCFunction>(run_loop), METH_O,
     "run_loop(spec) -> (rows, diverged, controller s, plant s): a whole closed-loop run (nsmc/sim/compiled_loop.py)"},
    {nullptr, nullptr, 0, nullptr}};

PyMethodDef stepper_methods[] = {
    {"step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(stepper_step)), METH_FASTCALL,
     "step(q, v, tau, h, integrator[, substeps=1]) -> (q, v): plant steps of h [s] with tau held"},
    {"aba_loop", reinterpret_cast<PyCFunction>(stepper_aba_loop), METH_VARARGS,
     "aba_loop(q_rows, v_rows, tau_rows, calls): aba calls times per row, nothing else (bench floor)"},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject StepperType = {PyVarObject_HEAD_INIT(nullptr, 0)};

PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "_nsmc_plant",
                          "nsmc's plant step and closed loop in C++ (nsmc/sim/native/plant_step.cpp, closed_loop.cpp)", -1,
                          module_methods};

// One of the module's types, filled in and readied (PyType_Ready's status).
int ready_type(PyTypeObject& type, const char* name, const char* doc, Py_ssize_t size, initproc init, destructor dealloc,
               PyMethodDef* methods) {
  type.tp_name = name;
  type.tp_doc = doc;
  type.tp_basicsize = size;
  type.tp_flags = Py_TPFLAGS_DEFAULT;
  type.tp_new = PyType_GenericNew;
  type.tp_init = init;
  type.tp_dealloc = dealloc;
  type.tp_methods = methods;
  return PyType_Ready(&type);
}

}  // namespace

PyMODINIT_FUNC PyInit__nsmc_plant() {
  import_array();
  if (ready_type(StepperType, "_nsmc_plant.Stepper",
                 "Stepper(model_text, damping, friction or None, friction_smoothing, ros2_gamma[, stribeck or None, "
                 "stribeck_velocity]): one plant",
                 sizeof(StepperObject), reinterpret_cast<initproc>(stepper_init), reinterpret_cast<destructor>(stepper_dealloc),
                 stepper_methods) < 0 ||
      ready_type(LawStepType, "_nsmc_plant.LawStep",
                 "LawStep(model_text, vector_space): one tick of a compiled law at a time (bind, then compute)",
                 sizeof(LawStepObject), reinterpret_cast<initproc>(law_step_init), reinterpret_cast<destructor>(law_step_dealloc),
                 law_step_methods) < 0)
    return nullptr;
  PyObject* module = PyModule_Create(&module_def);
  if (module == nullptr) return nullptr;
  for (auto [name, type] : {std::pair<const char*, PyTypeObject*>{"Stepper", &StepperType}, {"LawStep", &LawStepType}}) {
    Py_INCREF(type);
    if (PyModule_AddObject(module, name, reinterpret_cast<PyObject*>(type)) < 0) {
      Py_DECREF(type);
      Py_DECREF(module);
      return nullptr;
    }
  }
  return module;
}
