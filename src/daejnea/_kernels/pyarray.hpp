// NumPy arrays as kernel arguments, through the buffer protocol (for the bindings in core.cpp only).
//
// nanobind's ndarray caster imports a NumPy array through a DLPack capsule, about a microsecond per
// argument; the control step passes nineteen. This caster asks for the buffer instead: a C-contiguous
// array of exactly the element type (float64, or int64), writable for an output. Anything else is not
// converted but refused (a TypeError naming the signature), so a wrong array never becomes a silent copy.
// The argument holds a reference to the array for as long as it lives.
#pragma once

#include <nanobind/nanobind.h>

#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace dk_py {

template <class T, bool Writable>
struct Array {
  nanobind::object owner;
  T* ptr = nullptr;
  int nd = 0;
  std::size_t shp[4] = {0, 0, 0, 0};
  std::size_t n = 0;
  T* data() const { return ptr; }
  std::size_t size() const { return n; }
  std::size_t ndim() const { return static_cast<std::size_t>(nd); }
  std::size_t shape(std::size_t i) const { return shp[i]; }
};

template <class T>
inline bool format_matches(const char* f) {
  if (f == nullptr) return false;
  while (*f == '@' || *f == '=' || *f == '<') ++f;  // native / little-endian markers
  using U = std::remove_const_t<T>;
  if constexpr (std::is_same_v<U, double>) return f[0] == 'd' && f[1] == '\0';
  if constexpr (std::is_same_v<U, std::int64_t>) return (f[0] == 'l' || f[0] == 'q') && f[1] == '\0';
  return false;
}

}  // namespace dk_py

namespace nanobind::detail {

template <class T, bool Writable>
struct type_caster<dk_py::Array<T, Writable>> {
  using ArrayT = dk_py::Array<T, Writable>;
  // (in signatures and stubs: NDArray of the element type; outputs must be writable, every array C-contiguous)
  NB_TYPE_CASTER(ArrayT, (const_name<std::is_same_v<std::remove_const_t<T>, double>>(
                             "numpy.typing.NDArray[numpy.float64]", "numpy.typing.NDArray[numpy.int64]")))

  bool from_python(handle src, uint8_t, cleanup_list*) noexcept {
    Py_buffer view;
    const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (Writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(src.ptr(), &view, flags) != 0) {
      PyErr_Clear();
      return false;
    }
    bool ok = view.itemsize == static_cast<Py_ssize_t>(sizeof(T)) && dk_py::format_matches<T>(view.format) &&
              view.ndim >= 0 && view.ndim <= 4;
    if (ok) {
      value.owner = borrow(src);
      value.ptr = static_cast<T*>(view.buf);
      value.nd = view.ndim;
      value.n = 1;
      for (int i = 0; i < view.ndim; ++i) {
        value.shp[i] = static_cast<std::size_t>(view.shape[i]);
        value.n *= value.shp[i];
      }
    }
    PyBuffer_Release(&view);  // a NumPy array's memory stays put while the reference above holds it
    return ok;
  }

  static handle from_cpp(const Value& v, rv_policy, cleanup_list*) noexcept { return v.owner.inc_ref(); }
};

}  // namespace nanobind::detail
