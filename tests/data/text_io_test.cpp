// The line reader under the dataset readers: lines longer than its buffer, CRLF endings, a last line without a
// newline, and the field splitter's errors.
#include "data/text_io.h"

#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"

namespace vkp {
namespace {

using TextIoTest = test::TempDirTest;

TEST_F(TextIoTest, LinesLongerThanTheBufferCrlfAndNoFinalNewline) {
  const std::string long_line(100, 'x');
  std::ofstream(path("a.txt"), std::ios::binary) << "one\r\n" << long_line << "\n\nlast";
  data::LineReader in(path("a.txt"), 16);  // a 16-byte buffer grows for the 100-byte line
  std::string_view line;
  ASSERT_TRUE(in.next(line));
  EXPECT_EQ(line, "one");
  ASSERT_TRUE(in.next(line));
  EXPECT_EQ(line, long_line);
  ASSERT_TRUE(in.next(line));
  EXPECT_EQ(line, "");
  ASSERT_TRUE(in.next(line));
  EXPECT_EQ(line, "last");
  EXPECT_EQ(in.line_number(), 4u);
  EXPECT_FALSE(in.next(line));
}

TEST_F(TextIoTest, FieldsSplitAndReportColumns) {
  std::ofstream(path("b.txt"), std::ios::binary) << "1.5 \t 2  +3\n1,,2\n";
  data::LineReader in(path("b.txt"));
  const data::Columns abc("a b c");
  std::string_view line;
  ASSERT_TRUE(in.next(line));
  const data::Fields f(in, line, abc);
  EXPECT_EQ(f.real(0), 1.5);
  EXPECT_EQ(f.integer(1), 2);
  EXPECT_EQ(f.real(2), 3.0);
  test::expect_error([&] { f.integer(0); }, {"b.txt:1:", "a \"1.5\"", "not an integer"});
  ASSERT_TRUE(in.next(line));
  const data::Fields g(in, line, abc, ',');
  EXPECT_EQ(g.text(1), "");
  test::expect_error([&] { g.real(1); }, {"b.txt:2:", "b \"\"", "not a number"});
  test::expect_error([&] { data::Fields(in, "1,2,3,4", abc, ','); }, {"b.txt:2:", "4 fields, expected 3 (a b c)"});
}

}  // namespace
}  // namespace vkp
