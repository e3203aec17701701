#pragma once
// A check of a .vdb file against everything OpenVDB 10's io::File reads from it, done on the
// file's bytes before OpenVDB sees them: once it passes, OpenVDB reads the file without throwing
// midway, leaking or allocating from a corrupt length. Only what a map holds is accepted: float,
// int32 and vec3s trees of 5-4-3 nodes (full or half float) with linear transforms.
#include <filesystem>

namespace pvdb {

// Throws InputError(path, "not a readable .vdb file: <the first problem, where>") unless the
// file is one OpenVDB 10 reads whole. Maps the file; allocates at most a few bytes per leaf
// besides one decompressed node.
void check_vdb_file(const std::filesystem::path& path);

}  // namespace pvdb
