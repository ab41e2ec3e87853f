// lit/observation_files.h - an observation from image files + instruction + state, for command-line tools.
#pragma once

#include "lit/error.h"
#include "lit/observation.h"

#include <fstream>
#include <iterator>
#include <sstream>

namespace lit::tools {

// "0.1,-2,3e-2" -> floats; `what` names the flag in the error ("--state: 'x1' is not a number").
inline std::vector<float> parse_floats(const std::string& csv, const std::string& what = "--state") {
    std::vector<float> v;
    std::stringstream ss(csv);
    for (std::string item; std::getline(ss, item, ',');) {
        size_t used = 0;
        float x = 0;
        try {
            x = std::stof(item, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        if (used == 0 || item.find_first_not_of(" \t", used) != std::string::npos)
            throw Error(what + ": '" + item + "' is not a number (expected comma-separated numbers, e.g. 0.1,0,0.2)");
        v.push_back(x);
    }
    return v;
}

inline std::vector<uint8_t> read_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("cannot read " + path);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// an observation from camera=path.png|jpg specs; the image bytes live in buffers.
inline Observation observation_from_files(const std::vector<std::string>& specs, const std::string& instruction,
                                          const std::string& state_csv, uint64_t seed,
                                          std::vector<std::vector<uint8_t>>& buffers) {
    Observation obs;
    obs.instruction = instruction;
    obs.state = parse_floats(state_csv);
    obs.seed = seed;
    buffers.reserve(specs.size());
    for (const auto& spec : specs) {
        const auto eq = spec.find('=');
        if (eq == std::string::npos) throw Error("--image expects camera=path, got '" + spec + "'");
        const std::string path = spec.substr(eq + 1);
        const std::string ext = path.substr(path.find_last_of('.') + 1);
        const ImageEncoding enc = ext == "png" || ext == "PNG" ? ImageEncoding::png : ImageEncoding::jpeg;
        if (enc == ImageEncoding::jpeg && ext != "jpg" && ext != "jpeg" && ext != "JPG" && ext != "JPEG")
            throw Error(path + ": expected a .png, .jpg or .jpeg file");
        buffers.push_back(read_file(path));
        obs.images.push_back({spec.substr(0, eq), enc, 0, 0, buffers.back()});
    }
    return obs;
}

}  // namespace lit::tools
