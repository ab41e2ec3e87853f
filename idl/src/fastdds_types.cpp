// fastdds_types.cpp - the Fast DDS TopicDataType of each topic (fastdds_types.h): lit/msg.h's classes in the
// IDL's XCDR1 encoding (@final structs: plain CDR, fields in order, no headers), written and read by Fast CDR.
#include "fastdds_types.h"

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastrtps/utils/md5.h>

#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

namespace lit::wire {
namespace {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::SerializedPayload_t;
using Cdr = eprosima::fastcdr::Cdr;

template <class T> concept Struct = requires(const T& t) { t.fields(); };
template <class T> concept Keyed = requires(const T& t) { t.key(); };
template <class T> struct is_vector : std::false_type {};
template <class E> struct is_vector<std::vector<E>> : std::true_type {};
// sequences of numbers are one block for Fast CDR; sequences of strings or structs go element by element.
template <class T> struct is_block : std::false_type {};
template <class E> struct is_block<std::vector<E>> : std::bool_constant<std::is_arithmetic_v<E>> {};

template <class T> void write(Cdr& cdr, const T& v) {
    if constexpr (Struct<T>) {
        std::apply([&cdr](const auto&... f) { (write(cdr, f), ...); }, v.fields());
    } else if constexpr (std::is_enum_v<T>) {
        cdr << static_cast<uint32_t>(v);
    } else if constexpr (is_vector<T>::value && !is_block<T>::value) {
        cdr << static_cast<uint32_t>(v.size());
        for (const auto& e : v) write(cdr, e);
    } else {
        cdr << v;  // numbers, strings, number sequences
    }
}

struct Malformed {};

// `end` bounds every length read from the wire: a sequence claims no more elements than bytes remain.
template <class T> void read(Cdr& cdr, const char* end, T& v) {
    if constexpr (Struct<T>) {
        std::apply([&](auto&... f) { (read(cdr, end, f), ...); }, v.fields());
    } else if constexpr (std::is_enum_v<T>) {
        uint32_t x = 0;
        cdr >> x;
        v = T(x);  // any 32-bit value: the checks past deserialization refuse unknown ones
    } else if constexpr (is_vector<T>::value && !is_block<T>::value) {
        uint32_t n = 0;
        cdr >> n;
        if (n > size_t(end - cdr.getCurrentPosition())) throw Malformed{};
        v.resize(n);
        for (auto& e : v) read(cdr, end, e);
    } else {
        cdr >> v;
    }
}

// an upper bound on the encoded size: every value with its largest alignment padding.
template <class T> size_t size_bound(const T& v) {
    if constexpr (Struct<T>) {
        return std::apply([](const auto&... f) { return (size_t(0) + ... + size_bound(f)); }, v.fields());
    } else if constexpr (std::is_enum_v<T>) {
        return 4 + 3;
    } else if constexpr (std::is_same_v<T, std::string>) {
        return 4 + 3 + v.size() + 1;  // length, padding, characters, NUL
    } else if constexpr (is_block<T>::value) {
        using E = typename T::value_type;
        return 4 + 3 + v.size() * sizeof(E) + sizeof(E) - 1;
    } else if constexpr (is_vector<T>::value) {
        size_t n = 4 + 3;
        for (const auto& e : v) n += size_bound(e);
        return n;
    } else {
        return sizeof(T) + sizeof(T) - 1;
    }
}

constexpr uint32_t encapsulation_bytes = 4;

template <class T> class CdrType final : public dds::TopicDataType {
public:
    CdrType() {
        setName(msg::type_name<T>);
        // the payload pools start at an empty sample's size and grow to what is written (the profiles'
        // PREALLOCATED_WITH_REALLOC, Fast DDS's default): no worst-case preallocation
        m_typeSize = uint32_t(size_bound(T{})) + encapsulation_bytes;
        m_isGetKeyDefined = Keyed<T>;
    }
    bool serialize(void* data, SerializedPayload_t* payload) override {
        eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(payload->data), payload->max_size);
        Cdr cdr(buffer, Cdr::DEFAULT_ENDIAN, Cdr::DDS_CDR);
        payload->encapsulation = cdr.endianness() == Cdr::BIG_ENDIANNESS ? CDR_BE : CDR_LE;
        try {
            cdr.serialize_encapsulation();
            write(cdr, *static_cast<const T*>(data));
        } catch (const eprosima::fastcdr::exception::Exception&) {
            return false;  // NotEnoughMemoryException: cannot happen past getSerializedSizeProvider's bound
        }
        payload->length = uint32_t(cdr.getSerializedDataLength());
        return true;
    }
    // false for any payload that is not a valid sample, and nothing thrown: Fast CDR's BadParamException (an
    // encapsulation it refuses) out of here would cross take() and the listener thread and stop the process.
    bool deserialize(SerializedPayload_t* payload, void* data) override {
        try {
            char* bytes = reinterpret_cast<char*>(payload->data);
            eprosima::fastcdr::FastBuffer buffer(bytes, payload->length);
            Cdr cdr(buffer, Cdr::DEFAULT_ENDIAN, Cdr::DDS_CDR);
            cdr.read_encapsulation();
            payload->encapsulation = cdr.endianness() == Cdr::BIG_ENDIANNESS ? CDR_BE : CDR_LE;
            read(cdr, bytes + payload->length, *static_cast<T*>(data));
            return true;
        } catch (...) {  // Fast CDR's exceptions, Malformed, bad_alloc
            return false;
        }
    }
    std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
        return [data] { return uint32_t(size_bound(*static_cast<const T*>(data))) + encapsulation_bytes; };
    }
    void* createData() override { return new T(); }
    void deleteData(void* data) override { delete static_cast<T*>(data); }
    // the RTPS key hash: the key fields in big-endian CDR, through MD5 since a string key may exceed 16 bytes
    bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle, bool) override {
        if constexpr (Keyed<T>) {
            const auto key = static_cast<const T*>(data)->key();
            std::vector<char> bytes(std::apply([](const auto&... f) { return (size_t(0) + ... + size_bound(f)); }, key));
            eprosima::fastcdr::FastBuffer buffer(bytes.data(), bytes.size());
            Cdr cdr(buffer, Cdr::BIG_ENDIANNESS, Cdr::DDS_CDR);
            std::apply([&cdr](const auto&... f) { (write(cdr, f), ...); }, key);
            MD5 md5;  // Fast DDS's, in the global namespace
            md5.update(bytes.data(), uint32_t(cdr.getSerializedDataLength()));
            md5.finalize();
            for (size_t i = 0; i < sizeof md5.digest; ++i) handle->value[i] = md5.digest[i];  // marks it set
            return true;
        } else {
            return false;  // keyless
        }
    }
};

}  // namespace

eprosima::fastdds::dds::TopicDataType* make_fastdds_type(Topic t) {
    switch (t) {
        case Topic::policy_request: return new CdrType<msg::Request>();
        case Topic::policy_reply: return new CdrType<msg::Reply>();
        case Topic::control_request: return new CdrType<msg::ControlRequest>();
        case Topic::control_reply: return new CdrType<msg::ControlReply>();
        case Topic::metadata: return new CdrType<msg::Metadata>();
        case Topic::status: return new CdrType<msg::ServerStatus>();
    }
    return nullptr;
}

}  // namespace lit::wire
