// h5_write.h - the two writers every lit-sim HDF5 file uses: row-major arrays and scalar attributes.
#pragma once

#include <H5Cpp.h>

#include <cstdint>
#include <string>
#include <vector>

namespace lit::sim::h5 {

template <class T> const H5::PredType& type();
template <> inline const H5::PredType& type<float>() { return H5::PredType::NATIVE_FLOAT; }
template <> inline const H5::PredType& type<uint8_t>() { return H5::PredType::NATIVE_UINT8; }

// writes a row-major array; images (4-D) are chunked per frame and compressed, small arrays are stored plain.
template <class T>
void write(H5::Group& g, const std::string& name, std::vector<hsize_t> dims, const std::vector<T>& data) {
    H5::DataSpace space(int(dims.size()), dims.data());
    H5::DSetCreatPropList props;
    if (dims.size() == 4) {
        std::vector<hsize_t> chunk = dims;
        chunk[0] = 1;
        props.setChunk(int(chunk.size()), chunk.data());
        props.setDeflate(1);
    }
    H5::DataSet ds = g.createDataSet(name, type<T>(), space, props);
    ds.write(data.data(), type<T>());
}

inline void attr(H5::H5Object& o, const std::string& name, const std::string& value) {
    H5::StrType t(H5::PredType::C_S1, value.size() + 1);
    o.createAttribute(name, t, H5::DataSpace(H5S_SCALAR)).write(t, value.c_str());
}
inline void attr(H5::H5Object& o, const std::string& name, long value) {
    o.createAttribute(name, H5::PredType::NATIVE_LONG, H5::DataSpace(H5S_SCALAR)).write(H5::PredType::NATIVE_LONG, &value);
}

// text longer than an attribute may hold (64 KiB): a 1-D uint8 dataset of its bytes
inline void text(H5::Group& g, const std::string& name, const std::string& value) {
    write(g, name, {hsize_t(value.size())}, std::vector<uint8_t>(value.begin(), value.end()));
}

}  // namespace lit::sim::h5
